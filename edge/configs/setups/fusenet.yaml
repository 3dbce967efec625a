# FuseNet (Hazirbas et al. 2016): two VGG16-BN encoders, addition after each block,
# max-unpooling decoder. The paper: 86.5 mIoU on GMRP with T-Disp.
setup: fusenet
description: addition
family: fusenet
depth: 16
fusion: add
