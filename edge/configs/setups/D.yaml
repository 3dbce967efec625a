# Setup D: RTFNet50, DFM at the last fusion point only (addition elsewhere).
# GTX 1080 Ti: 90.2 mIoU, 26.4 ms.
setup: D
description: DFM at the last fusion point
family: rtfnet
depth: 50
fusion: dfm
fusion_points: [5]
# the same DFM as setup E (see E.yaml), at one fusion point
dfm_kernel_size: 3
dfm_groups: 16
dfm_reduction: 16
dfm_mixture: 4
