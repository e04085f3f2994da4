"""The paper's Table 1, Tables 2–4 with Fig. 5, and Figs. 3–4 with the training curves."""
