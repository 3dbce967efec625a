# Setup E: DFM-RTFNet, RTFNet50 with DFMs at all five fusion points.
# GTX 1080 Ti: 92.6 mIoU, 28.1 ms (13.8 % over A). The kernel groups G and the
# generator reduction r are the project's choice that keeps E within that
# overhead (see edge/models/fusion.py and the README).
setup: E
description: DFM at all five points (DFM-RTFNet)
family: rtfnet
depth: 50
fusion: dfm
fusion_points: [1, 2, 3, 4, 5]
dfm_kernel_size: 3
dfm_groups: 16
dfm_reduction: 16
dfm_mixture: 4
