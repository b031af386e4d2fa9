# outdoor_robot: a fast outdoor delivery robot (RMS paper §5.1: "high mobility not unlike autonomous
# vehicles", varied data, stringent requirements) on a smaller on-board computer than a car: a little
# looser on accuracy than the car (gamma 0.07, which the paper's MonoDepth, 0.061, meets), twice as strict
# on latency (tau 50 ms, 20 fps), 100 MB. Starts from the car preset (KITTI, Table 3 recipes, Table 5 schemes).
preset: car
name: outdoor_robot
candidates:
  - {name: monodepth, options: {input_size: [192, 640], min_depth: 0.001, max_depth: 80.0}}
  - {name: speed, options: {input_size: [192, 640], min_depth: 0.001, max_depth: 80.0}}
  - {name: speed_050, options: {input_size: [192, 640], min_depth: 0.001, max_depth: 80.0}}
  - {name: fastdepth, options: {input_size: [192, 640], min_depth: 0.001, max_depth: 80.0}}
budgets: {gamma: 0.07, tau_ms: 50.0, size_mb: 100.0}
target: {backend: onnxruntime, threads: 4, runs: 100, warmup: 10}
