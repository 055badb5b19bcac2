# metrics.csv plus Weights & Biases. WANDB_MODE (online/offline/disabled) wins over `mode`.
backend: wandb
project: infodist
entity: null
group: null               # null: the Hydra sweep dir name in a -m sweep, none otherwise
mode: offline
