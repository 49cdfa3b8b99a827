# The paper's ablations on shapes_ow v2 (`make paper-tables` -> tools/paper_tables.py).
# runs: one training run per (recipe, seed); the seed goes in as SEED, the output folder is
# output/paper_tables/<recipe>_s<seed>. Table 5's checkpoints get 3 seeds, every other
# ablation 2. tables: each row names a recipe and the mining mode it is evaluated
# with; unknown metrics on val_open, known PQ on val_closed (and on val_open) with that mode.
# Mining "hierarchy_tuned": hierarchy mining with K chosen per run on val_open_tune (the tool's
# TUNE_TOP_K grid, highest unknown PQ there).
recipes:
  baseline: {config: configs/shapes_ow/mask2former_mnv2.yaml, seeds: [42, 43, 44]}
  hyp2former: {config: configs/shapes_ow/hyp2former_mnv2.yaml, seeds: [42, 43, 44]}
  leaf_only: {config: configs/shapes_ow/hyp2former_mnv2_leaf_only.yaml, seeds: [42, 43]}
  h3: {config: configs/shapes_ow/hyp2former_mnv2_h3.yaml, seeds: [42, 43]}
  h5: {config: configs/shapes_ow/hyp2former_mnv2_h5.yaml, seeds: [42, 43]}
  c0: {config: configs/shapes_ow/hyp2former_mnv2_c0.yaml, seeds: [42, 43]}
  c1: {config: configs/shapes_ow/hyp2former_mnv2_c1.yaml, seeds: [42, 43]}
# Training order: Table 5's seed-42 pair first (the zoo), then the other seeds of Table 5,
# then the ablations table by table (Table 6, Table 7, curvature), so that each table gets all
# its seeds before the next one starts. Interrupted runs are always resumed before new ones start.
order: [baseline_s42, hyp2former_s42, baseline_s43, hyp2former_s43, baseline_s44, hyp2former_s44,
        leaf_only_s42, h3_s42, leaf_only_s43, h3_s43, h5_s42, h5_s43, c0_s42, c0_s43, c1_s42, c1_s43]
tables:
  table5:
    title: "Table 5: hierarchical regularization and semantic unknown mining"
    rows:
      - {label: "no hierarchy, all remaining", recipe: baseline, mining: all_remaining}
      - {label: "hierarchy, all remaining", recipe: hyp2former, mining: all_remaining}
      - {label: "hierarchy, hierarchy mining", recipe: hyp2former, mining: hierarchy}
      - {label: "hierarchy, hierarchy mining, K tuned", recipe: hyp2former, mining: hierarchy_tuned}
  # Tables 6, 7 and the curvature: the paper evaluates them without mining (their H4 / c = 0.1 rows
  # are Table 5's "hierarchy, all remaining" row: 11.33 / 16.06 / 70.55), so the "all remaining"
  # rows are the paper's protocol; the "hierarchy mining" rows show the full method as well.
  table6:
    title: "Table 6: L_leaf only vs L_leaf + L_ancestor (the paper's protocol: all remaining; then with hierarchy mining)"
    rows:
      - {label: "L_leaf, all remaining", recipe: leaf_only, mining: all_remaining}
      - {label: "L_leaf + L_ancestor, all remaining", recipe: hyp2former, mining: all_remaining}
      - {label: "L_leaf, hierarchy mining", recipe: leaf_only, mining: hierarchy}
      - {label: "L_leaf + L_ancestor, hierarchy mining", recipe: hyp2former, mining: hierarchy}
  table7:
    title: "Table 7: hierarchy depth (the paper's protocol: all remaining; then with hierarchy mining)"
    rows:
      - {label: "H3 (coarser), all remaining", recipe: h3, mining: all_remaining}
      - {label: "H4 (default), all remaining", recipe: hyp2former, mining: all_remaining}
      - {label: "H5 (finer), all remaining", recipe: h5, mining: all_remaining}
      - {label: "H3 (coarser), hierarchy mining", recipe: h3, mining: hierarchy}
      - {label: "H4 (default), hierarchy mining", recipe: hyp2former, mining: hierarchy}
      - {label: "H5 (finer), hierarchy mining", recipe: h5, mining: hierarchy}
  curvature:
    title: "Curvature c (the paper's protocol: all remaining; then with hierarchy mining)"
    rows:
      - {label: "c = 0 (Euclidean), all remaining", recipe: c0, mining: all_remaining}
      - {label: "c = 0.1 (default), all remaining", recipe: hyp2former, mining: all_remaining}
      - {label: "c = 1, all remaining", recipe: c1, mining: all_remaining}
      - {label: "c = 0 (Euclidean), hierarchy mining", recipe: c0, mining: hierarchy}
      - {label: "c = 0.1 (default), hierarchy mining", recipe: hyp2former, mining: hierarchy}
      - {label: "c = 1, hierarchy mining", recipe: c1, mining: hierarchy}
