# shapes_ow v2 hierarchy, 3 levels (H3, the coarser variant for the depth ablation, paper
# Table 7): root -> {object, background, ignored} -> class. The same classes as
# shapes_ow.yaml (H4) without the families and stuff groups. Held-out classes are not recorded
# (they would sit directly under `object`).
root:
  object: [triangle, square, rhombus, rectangle, circle, ellipse, half_disc, quarter_disc,
           plus, tee, ell, letter_h, star4, star5, star6, star8,
           ring, square_frame, diamond_frame, oval_frame]
  background: [stripes, checker, clouds, grain, blobs, scribbles, fragments, specks]
  ignored: []
