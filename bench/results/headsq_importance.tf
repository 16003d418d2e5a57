# value importance (piecewise linear)
0 0.05
300 0.05
600 1
4000 1
