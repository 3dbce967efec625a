# The paper's ablation table (Tab. I), transcribed as data for edge-profile.
# Source: H. Wang, R. Fan, Y. Sun, M. Liu, "Dynamic Fusion Module Evolves Drivable
# Area and Road Anomaly Detection: A Benchmark and Algorithms", Tab. I
# ("The Experimental Results of Our Ablation Studies"); also BRIEF §4.
# Runtime: one NVIDIA GeForce GTX 1080 Ti, 320x480 input, T-Disp second modality.
# mIoU in percent on GMRP (mean over drivable area and road anomaly); runtime in ms;
# eta = (mIoU_i - mIoU_A) / (runtime_i - runtime_A) in %/ms, as printed (A has none).
source: "Wang, Fan, Sun, Liu: Dynamic Fusion Module Evolves Drivable Area and Road Anomaly Detection: A Benchmark and Algorithms, Tab. I (ablation study)"
hardware: "NVIDIA GeForce GTX 1080 Ti"
input_size: [320, 480]
second_modality: tdisp
baseline: A
rows:
  A: {backbone: RTFNet50, fusion: "Addition", miou: 89.3, runtime_ms: 24.7, eta: null}
  B: {backbone: RTFNet50, fusion: "Concatenation", miou: 88.6, runtime_ms: 25.3, eta: -1.17}
  C: {backbone: RTFNet50, fusion: "First DFM", miou: 89.7, runtime_ms: 25.9, eta: 0.33}
  D: {backbone: RTFNet50, fusion: "Last DFM", miou: 90.2, runtime_ms: 26.4, eta: 0.53}
  E: {backbone: RTFNet50, fusion: "All DFMs", miou: 92.6, runtime_ms: 28.1, eta: 0.97}
  F: {backbone: RTFNet50, fusion: "D-A Operators", miou: 90.8, runtime_ms: 27.6, eta: 0.52}
  G: {backbone: RTFNet101, fusion: "Addition", miou: 91.3, runtime_ms: 31.2, eta: 0.31}
