# shapes_ow v2 hierarchy, 5 levels (H5, the finer variant for the depth ablation, paper
# Table 7): root -> {object, background, ignored} -> kind -> family / group -> class.
# The same classes and families as shapes_ow.yaml (H4), with one more level above them:
#   object: `compact` (filled convex-ish silhouettes: polygon, round) and `intricate`
#     (non-convex or hollow silhouettes: block, star, frame);
#   background: `surface` (region textures: pattern, natural) and `clutter` (amorphous
#     clutter split into `solid` pieces (blobs, fragments) and `sparse` marks (scribbles,
#     specks)).
# No node has a single child.
root:
  object:
    compact:
      polygon: [triangle, square, rhombus, rectangle, {held_out: trapezoid}]
      round: [circle, ellipse, half_disc, quarter_disc, {held_out: crescent}]
    intricate:
      block: [plus, tee, ell, letter_h, {held_out: zigzag}]
      star: [star4, star5, star6, star8, {held_out: star3}]
      frame: [ring, square_frame, diamond_frame, oval_frame, {held_out: triangle_frame}]
  background:
    surface:
      pattern: [stripes, checker]
      natural: [clouds, grain]
    clutter:
      solid: [blobs, fragments]
      sparse: [scribbles, specks]
  ignored: []
