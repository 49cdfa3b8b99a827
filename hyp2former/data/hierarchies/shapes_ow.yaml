# shapes_ow hierarchy, 4 levels (H4): root -> {object, background, ignored} -> super-category -> class.
# Things group by silhouette family (polygon, round, block); the three stuff textures share one
# `texture` parent so that every leaf sits at level 0. Each family records its held-out class
# ({held_out: ...}), which appears only in val_open as `unknown`; held-out classes get no proxy.
root:
  object:
    polygon: [triangle, square, pentagon, {held_out: hexagon}]
    round: [circle, ring, half_disc, {held_out: crescent}]
    block: [plus, tee, ell, {held_out: letter_h}]
  background:
    texture: [stripes, checker, noise]
  ignored: []
