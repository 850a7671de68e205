name: hover
description: >
  Hovering with the baseline wingbeat (digitised Drosophila, paper Fig. 9); no
  controller yet, so the free fly drifts and tumbles within tenths of a second.
duration: 0.2
