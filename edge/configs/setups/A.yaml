# Setup A of the paper's ablation (Tab. I): RTFNet50, element-wise addition at all
# five fusion points (the baseline). GTX 1080 Ti: 89.3 mIoU, 24.7 ms.
setup: A
description: addition (baseline)
family: rtfnet
depth: 50
fusion: add
