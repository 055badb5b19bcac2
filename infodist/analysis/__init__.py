"""The paper's analyses: feature rank (Fig. 5b) and off-path state visitation (Fig. 5a)."""
