# Table 3 speedups (called by tables.py):
#   gnuplot -e 'datafile="..."; outfile="..."; nblocks=N' speedup.gp
set terminal pngcairo size 900,560 enhanced font "DejaVu Sans,10"
set output outfile
set key outside right top font ",8"
set grid
set logscale y
set xlabel "image error level (0 = standard image)"
set ylabel "render speedup over level 0"
set xtics 0,1,4
set xrange [-0.2:4.2]
set title "Table 3: render speedup per image error level (mdtrender sweep)"
plot for [i=0:nblocks-1] datafile index i using 1:2 with linespoints pt (i%7)+1 lw 1.5 \
     title columnheader(1) noenhanced
