# shapes_ow v2 hierarchy, 4 levels (H4, the default): root -> {object, background, ignored}
# -> family / stuff group -> class. Things group by the silhouette trait that defines each
# family (generator docstring, rule 1); stuff by kind of surface (pattern, natural) and the
# amorphous clutter classes. Each family records its held-out class ({held_out: ...}): it
# appears only in val_open_tune / val_open as `unknown` and gets no proxy. The two
# out-of-taxonomy held-out classes (wave, bolt) belong to no family and are not recorded.
root:
  object:
    polygon: [triangle, square, rhombus, rectangle, {held_out: trapezoid}]
    round: [circle, ellipse, half_disc, quarter_disc, {held_out: crescent}]
    block: [plus, tee, ell, letter_h, {held_out: zigzag}]
    star: [star4, star5, star6, star8, {held_out: star3}]
    frame: [ring, square_frame, diamond_frame, oval_frame, {held_out: triangle_frame}]
  background:
    pattern: [stripes, checker]
    natural: [clouds, grain]
    clutter: [blobs, scribbles, fragments, specks]
  ignored: []
