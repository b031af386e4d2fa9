# edge_cpu: a small embedded CPU (2 threads, ONNX Runtime) that must run depth at 30 fps next to other work:
# tau 33 ms, 10 MB, gamma 0.2. Indoor data as indoor_robot (NYU; override data.root), only the light
# candidates at 192x256, and INT8 / structured pruning among the schemes since they are what cuts CPU latency.
preset: indoor_robot
name: edge_cpu
candidates:
  - {name: speed, options: {input_size: [192, 256], min_depth: 0.001, max_depth: 10.0}}
  - {name: speed_050, options: {input_size: [192, 256], min_depth: 0.001, max_depth: 10.0}}
  - {name: speed_96x128, options: {min_depth: 0.001, max_depth: 10.0}}
  - {name: fastdepth, options: {input_size: [192, 256], min_depth: 0.001, max_depth: 10.0}}
schemes: [fp32, fp16, int8, prune:0.1, sprune:0.25, sprune:0.25+int8]
budgets: {gamma: 0.2, tau_ms: 33.0, size_mb: 10.0}
target: {backend: onnxruntime, threads: 2, runs: 100, warmup: 10}
