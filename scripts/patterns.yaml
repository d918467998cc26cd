# The five shipped one-second patterns (in the spirit of the paper's Figure 11).
# make_midi.py turns each entry into midi/<name>.mid.
#
#   meter: time signature of the bar; bpm: beats (of the meter's denominator) per minute
#   grid:  steps per bar; hits: one token per step, separated by spaces:
#            R / L   a stroke of the right / left arm (velocity 90)
#            R! / L! an accented stroke (velocity 120)
#            r / l   a soft stroke (velocity 55)
#            .       a rest
# Every bar below lasts exactly 1 s.

straight_eighths:
  meter: 4/4
  bpm: 240
  grid: 8
  hits: "R L R L R L R L"

waltz_3_4:
  meter: 3/4
  bpm: 180
  grid: 6
  hits: "R! . L R L ."

triplets:
  meter: 2/4
  bpm: 120
  grid: 6
  hits: "R L R L R L"

syncopated:
  meter: 4/4
  bpm: 240
  grid: 16
  hits: "R . . L . . R . . L . R . L . ."

accented:
  meter: 4/4
  bpm: 240
  grid: 8
  hits: "R! l r L! r l R! l"
