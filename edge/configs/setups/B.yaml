# Setup B: RTFNet50, concatenation + 1x1 conv (2C -> C) + BN at the five points.
# GTX 1080 Ti: 88.6 mIoU, 25.3 ms.
setup: B
description: concatenation
family: rtfnet
depth: 50
fusion: concat
fusion_points: [1, 2, 3, 4, 5]
