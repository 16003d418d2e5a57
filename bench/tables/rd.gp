# Rate-distortion plot for one volume (called by tables.py):
#   gnuplot -e 'datafile="..."; outfile="..."; nblocks=N; vol="..."; kind="psnr|maxerr"; ylo=..; yhi=..' rd.gp
# datafile: one block per series (first line the quoted title, then "bits_per_sample value"),
# blocks separated by two blank lines; lossless points are drawn as vertical lines.
set terminal pngcairo size 900,620 enhanced font "DejaVu Sans,10"
set output outfile
set datafile missing "NaN"
set key outside right top vertical spacing 1.1 font ",9"
set grid
set xlabel "bits per sample"
set logscale x 2
set xrange [*:*]
if (kind eq "psnr") {
  set ylabel "PSNR (dB), peak = max - min"
  set yrange [ylo:yhi]
  set title sprintf("%s: rate vs PSNR", vol) noenhanced
} else {
  set ylabel "max abs error / {/Symbol s}"
  set logscale y
  set yrange [ylo:yhi]
  set title sprintf("%s: rate vs max abs error", vol) noenhanced
}
plot for [i=0:nblocks-1] datafile index i using 1:2 with linespoints pt (i%7)+1 lw 1.5 \
     title columnheader(1) noenhanced
