# Setup C: RTFNet50, DFM at the first fusion point only (addition elsewhere).
# GTX 1080 Ti: 89.7 mIoU, 25.9 ms.
setup: C
description: DFM at the first fusion point
family: rtfnet
depth: 50
fusion: dfm
fusion_points: [1]
