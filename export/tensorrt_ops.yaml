# TensorRT's ONNX parser operator support, as data for `edge-export check-trt`.
#
# Source: onnx/onnx-tensorrt docs/operators.md, "TensorRT 10.15 supports operators in
# the inclusive range of opset 9 to opset 24" (the operator support matrix).
# `types` are the "Supported Types" column, checked against the node's first input
# (its output for source ops such as Constant). `rules` encode the "Restrictions"
# column where they are machine-checkable:
#   spatial_rank: [ranks]           rank of input 0 minus 2 (N, C first) must be listed
#   attr_all_ones: name             an INTS attribute, when present, must be all ones
#   attr_in: {name, values, default}  attribute value (or default) must be listed
#   attr_equals: {name, value, default}
#   input_constant: index           input `index`, when present, must be an initializer
#                                   or a Constant node's output
#   input_constant_false: index     as input_constant, and its value must be false
#   zero_point_zero: index          input `index`, when present and constant, is all zeros
#   max_outputs: n                  at most n outputs (e.g. MaxPool without Indices)
#   no_attrs: [names]               these attributes must be absent
# Ops listed with `supported: false` are "N" in the table. Ops not listed at all are
# unknown to the parser; it tries to load them as plugins (op_type = plugin name, with
# `plugin_version` / `plugin_namespace` attributes), which check-trt reports as plugin
# nodes when those attributes are present and as offending otherwise.

tensorrt_version: "10.15"
source: "onnx/onnx-tensorrt docs/operators.md (TensorRT 10.15)"
opset: {min: 9, max: 24}

type_sets:
  F: [FP32, FP16, BF16]
  FI: [FP32, FP16, BF16, INT32, INT64]
  FIB: [FP32, FP16, BF16, INT32, INT64, BOOL]
  FH: [FP32, FP16]
  B: [BOOL]

ops:
  Abs: {types: FI}
  Acos: {types: F}
  Acosh: {types: F}
  Add: {types: FI}
  AffineGrid: {supported: false}
  And: {types: B}
  ArgMax: {types: FI}
  ArgMin: {types: FI}
  Asin: {types: F}
  Asinh: {types: F}
  Atan: {types: F}
  Atanh: {types: F}
  Attention: {types: [FP32, FP16, BF16, INT8, FP8]}
  AveragePool: {types: F, rules: [{spatial_rank: [2, 3]}, {attr_all_ones: dilations}]}
  BatchNormalization: {types: F}
  Bernoulli: {supported: false}
  BitShift: {supported: false}
  BitwiseAnd: {supported: false}
  BitwiseNot: {supported: false}
  BitwiseOr: {supported: false}
  BitwiseXor: {supported: false}
  BlackmanWindow: {types: FH}
  Cast: {types: [FP32, FP16, BF16, INT32, INT64, UINT8, BOOL]}
  CastLike: {types: [FP32, FP16, BF16, INT32, INT64, UINT8, BOOL]}
  Ceil: {types: F}
  Col2Im: {supported: false}
  Celu: {types: F}
  CenterCropPad: {supported: false}
  Clip: {types: F}
  Compress: {supported: false}
  Concat: {types: FIB}
  ConcatFromSequence: {supported: false}
  Constant: {types: [FP32, FP16, BF16, FP8, FP4, INT4, INT32, INT64, BOOL],
             rules: [{no_attrs: [sparse_value, value_string, value_strings]}]}
  ConstantOfShape: {types: [FP32, FP16, BF16, FP8, FP4, INT4, INT32, INT64, BOOL]}
  Conv: {types: F}
  ConvInteger: {supported: false}
  ConvTranspose: {types: F}
  Cos: {types: F}
  Cosh: {types: F}
  CumSum: {types: F, rules: [{input_constant: 1}]}
  DFT: {supported: false}
  DeformConv: {types: FH}
  DepthToSpace: {types: FI}
  DequantizeLinear: {types: [INT8, FP8, FP4, INT4], rules: [{zero_point_zero: 2}]}
  Det: {supported: false}
  Div: {types: FI}
  Dropout: {types: F, rules: [{input_constant_false: 2}]}
  DynamicQuantizeLinear: {supported: false}
  Einsum: {types: F}
  Elu: {types: F}
  Equal: {types: FI}
  Erf: {types: F}
  Exp: {types: F}
  Expand: {types: FIB}
  EyeLike: {types: FIB}
  Flatten: {types: FIB}
  Floor: {types: F}
  Gather: {types: FIB}
  GatherElements: {types: FIB}
  GatherND: {types: FIB}
  Gelu: {types: [FP32, FP16, BF16, INT8, INT32, INT64]}
  Gemm: {types: F}
  GlobalAveragePool: {types: F}
  GlobalLpPool: {types: F}
  GlobalMaxPool: {types: F}
  Greater: {types: FI}
  GreaterOrEqual: {types: FI}
  GridSample: {types: FH}
  GroupNormalization: {types: F}
  GRU: {types: F}
  HammingWindow: {types: FH}
  HannWindow: {types: FH}
  HardSigmoid: {types: F}
  HardSwish: {types: F}
  Hardmax: {types: F}
  Identity: {types: FIB}
  If: {types: FIB}
  ImageScaler: {types: F}
  ImageDecoder: {supported: false}
  InstanceNormalization: {types: F}
  IsInf: {types: F}
  IsNaN: {types: FI}
  LayerNormalization: {types: F, rules: [{max_outputs: 1}]}
  LeakyRelu: {types: F}
  Less: {types: FI}
  LessOrEqual: {types: FI}
  Log: {types: F}
  LogSoftmax: {types: F}
  Loop: {types: FIB}
  LRN: {types: F}
  LSTM: {types: F, rules: [{attr_equals: {name: input_forget, value: 0, default: 0}},
                           {attr_equals: {name: layout, value: 0, default: 0}}]}
  LpNormalization: {types: F}
  LpPool: {types: F, rules: [{attr_all_ones: dilations}]}
  MatMul: {types: F}
  MatMulInteger: {supported: false}
  Max: {types: FI}
  MaxPool: {types: F, rules: [{spatial_rank: [2, 3]}, {max_outputs: 1},
                              {attr_all_ones: dilations}]}
  MaxRoiPool: {supported: false}
  MaxUnpool: {supported: false}
  Mean: {types: [FP32, FP16, BF16, FP8, INT32, INT64]}
  MeanVarianceNormalization: {types: F}
  MelWeightMatrix: {supported: false}
  Min: {types: FI}
  Mish: {types: FH}
  Mod: {types: FI}
  Mul: {types: FI}
  Multinomial: {supported: false}
  Neg: {types: FI}
  NegativeLogLikelihoodLoss: {supported: false}
  NonMaxSuppression: {types: FH}
  NonZero: {types: FH}
  Not: {types: B}
  OneHot: {types: FIB, rules: [{input_constant: 1}]}
  Optional: {supported: false}
  OptionalGetElement: {supported: false}
  OptionalHasElement: {supported: false}
  Or: {types: B}
  Pad: {types: FI}
  ParametricSoftplus: {types: F}
  Pow: {types: FI}
  PRelu: {types: F}
  QLinearConv: {supported: false}
  QLinearMatMul: {supported: false}
  QuantizeLinear: {types: F, rules: [{zero_point_zero: 2}]}
  RandomNormal: {types: F}
  RandomNormalLike: {types: F}
  RandomUniform: {types: F}
  RandomUniformLike: {types: F}
  Range: {types: FI}
  Reciprocal: {types: F}
  ReduceL1: {types: FI, rules: [{input_constant: 1}]}
  ReduceL2: {types: FI, rules: [{input_constant: 1}]}
  ReduceLogSum: {types: FI, rules: [{input_constant: 1}]}
  ReduceLogSumExp: {types: FI, rules: [{input_constant: 1}]}
  ReduceMax: {types: FI, rules: [{input_constant: 1}]}
  ReduceMean: {types: FI, rules: [{input_constant: 1}]}
  ReduceMin: {types: FI, rules: [{input_constant: 1}]}
  ReduceProd: {types: FI, rules: [{input_constant: 1}]}
  ReduceSum: {types: FI, rules: [{input_constant: 1}]}
  ReduceSumSquare: {types: FI, rules: [{input_constant: 1}]}
  RegexFullMatch: {supported: false}
  Relu: {types: FI}
  Reshape: {types: FIB}
  Resize: {types: F, rules: [
    {attr_in: {name: coordinate_transformation_mode, default: half_pixel,
               values: [half_pixel, pytorch_half_pixel, tf_half_pixel_for_nn, asymmetric,
                        align_corners]}},
    {attr_in: {name: mode, default: nearest, values: [nearest, linear]}},
    {attr_in: {name: nearest_mode, default: round_prefer_floor,
               values: [floor, ceil, round_prefer_floor, round_prefer_ceil]}},
    {attr_in: {name: keep_aspect_ratio_policy, default: stretch, values: [stretch]}},
    {attr_equals: {name: antialias, value: 0, default: 0}}]}
  ReverseSequence: {types: FIB}
  RMSNormalization: {types: F}
  RNN: {types: F}
  RoiAlign: {types: FH}
  RotaryEmbedding: {types: F}
  Round: {types: F}
  STFT: {types: [FP32], rules: [{input_constant: 2}]}
  ScaledTanh: {types: F}
  Scan: {types: F}
  Scatter: {types: FI}
  ScatterElements: {types: FI}
  ScatterND: {types: FI, rules: [{attr_in: {name: reduction, default: none, values: [none]}}]}
  Selu: {types: F}
  SequenceAt: {supported: false}
  SequenceConstruct: {supported: false}
  SequenceEmpty: {supported: false}
  SequenceErase: {supported: false}
  SequenceInsert: {supported: false}
  SequenceLength: {supported: false}
  SequenceMap: {supported: false}
  Shape: {types: FIB}
  Shrink: {types: FI}
  Sigmoid: {types: F}
  Sign: {types: FI}
  Sin: {types: F}
  Sinh: {types: F}
  Size: {types: FIB}
  Slice: {types: FIB}
  Softmax: {types: F}
  SoftmaxCrossEntropyLoss: {supported: false}
  Softplus: {types: F}
  Softsign: {types: F}
  SpaceToDepth: {types: FI}
  Split: {types: FIB}
  SplitToSequence: {supported: false}
  Sqrt: {types: F}
  Squeeze: {types: FIB, rules: [{input_constant: 1}]}
  StringConcat: {supported: false}
  StringNormalizer: {supported: false}
  StringSplit: {supported: false}
  Sub: {types: FI}
  Sum: {types: FI}
  Tan: {types: F}
  Tanh: {types: F}
  TensorScatter: {types: [FP32, FP16, BF16, INT32]}
  TfIdfVectorizer: {supported: false}
  ThresholdedRelu: {types: F}
  Tile: {types: FIB}
  TopK: {types: FI, rules: [{attr_equals: {name: sorted, value: 1, default: 1}}]}
  Transpose: {types: FIB}
  Trilu: {types: FIB}
  Unique: {supported: false}
  Unsqueeze: {types: FIB, rules: [{input_constant: 1}]}
  Upsample: {types: F}
  Where: {types: FIB}
  Xor: {types: B}
