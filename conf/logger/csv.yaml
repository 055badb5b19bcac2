# metrics.csv in the run dir only (always written, whatever the backend).
backend: csv
