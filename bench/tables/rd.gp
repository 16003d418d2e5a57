# Rate-distortion plot for one volume (called by tables.py):
#   gnuplot -e 'datafile="..."; llfile="..."; outfile="..."; nblocks=N; nll=M; vol="...";
#               kind="psnr|maxerr"; ylo=..; yhi=..' rd.gp
# datafile: one block per lossy series (first line the quoted title, then
# "bits_per_sample value"), blocks separated by two blank lines. llfile: the lossless points,
# one block each, drawn as dashed vertical lines (a lossless code has no finite error).
set terminal pngcairo size 1000,760 enhanced font "DejaVu Sans,10"
set output outfile
set key below maxrows 6 font ",9" spacing 1.1
set grid
set xlabel "bits per sample"
set logscale x 2
set yrange [ylo:yhi]
if (kind eq "psnr") {
  set ylabel "PSNR (dB), peak = max - min"
  set title sprintf("%s: rate vs PSNR (up and left is better)", vol) noenhanced
} else {
  set ylabel "max abs error / {/Symbol s}"
  set logscale y
  set format y "10^{%L}"
  set title sprintf("%s: rate vs max abs error (down and left is better)", vol) noenhanced
}
plot for [i=0:nblocks-1] datafile index i using 1:2 with linespoints pt (i%7)+1 ps 1.2 lw 1.8 \
       title columnheader(1) noenhanced, \
     for [j=0:nll-1] llfile index j using 1:2 with lines dt 2 lw 2 \
       title columnheader(1) noenhanced
