# DFM-FuseNet: FuseNet with DFMs in place of its five additions. The paper: 90.1 mIoU.
setup: dfm-fusenet
description: DFM at all five points
family: fusenet
depth: 16
fusion: dfm
fusion_points: [1, 2, 3, 4, 5]
dfm_groups: 16
dfm_reduction: 16
