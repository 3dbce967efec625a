# Setup F: RTFNet50 with the depth-aware operators of Wang & Neumann (2018): at each
# fusion point F_r + PW(DADW(F_t)), a depth-aware depthwise 3x3 conv guided by the
# second modality followed by a pointwise 1x1 conv, and depth-aware average pooling
# in place of the RGB stem's max pooling. GTX 1080 Ti: 90.8 mIoU, 27.6 ms.
setup: F
description: depth-aware operators
family: rtfnet
depth: 50
fusion: depth_aware
fusion_points: [1, 2, 3, 4, 5]
da_alpha: 8.3
da_pool: true
