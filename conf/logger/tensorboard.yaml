# metrics.csv plus TensorBoard event files in <run_dir>/tensorboard.
backend: tensorboard
