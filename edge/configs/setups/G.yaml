# Setup G: RTFNet101, addition. GTX 1080 Ti: 91.3 mIoU, 31.2 ms.
setup: G
description: addition
family: rtfnet
depth: 101
fusion: add
