# Figure 5 montage of four PNGs from mdtrender (called by tables.py):
#   gnuplot -e 'outfile="..."; img0="..."; ...; t0="..."; ...; w=512' montage.gp
set terminal pngcairo size 4*w, w+40 font "DejaVu Sans,14"
set output outfile
set multiplot layout 1,4
unset border; unset tics; unset key
set size ratio -1
set lmargin 0; set rmargin 0; set bmargin 0; set tmargin 2
set xrange [0:w-1]; set yrange [0:w-1]
set title t0 noenhanced
plot img0 binary filetype=png with rgbimage
set title t1 noenhanced
plot img1 binary filetype=png with rgbimage
set title t2 noenhanced
plot img2 binary filetype=png with rgbimage
set title t3 noenhanced
plot img3 binary filetype=png with rgbimage
unset multiplot
