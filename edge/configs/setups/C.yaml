# Setup C: RTFNet50, DFM at the first fusion point only (addition elsewhere).
# GTX 1080 Ti: 89.7 mIoU, 25.9 ms.
setup: C
description: DFM at the first fusion point
family: rtfnet
depth: 50
fusion: dfm
fusion_points: [1]
# the same DFM as setup E (see E.yaml), at one fusion point
dfm_kernel_size: 3
dfm_groups: 16
dfm_reduction: 16
dfm_mixture: 4
