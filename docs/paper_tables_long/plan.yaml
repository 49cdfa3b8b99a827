# Table 5 on the long-schedule zoo pair (`python tools/paper_tables.py --plan
# docs/paper_tables_long/plan.yaml --work output/paper_tables_long --docs docs/paper_tables_long`).
# The schedule (20,000 iterations) is fixed in the configs before training. Seed 42 is the zoo
# pair; seeds 43 and 44 follow only if the machines allow (tables.md says how many are in).
recipes:
  # keep_weights: a finished run's record also holds its fp16 weights, from which the zoo is packaged
  baseline: {config: configs/shapes_ow/mask2former_mnv2_long.yaml, seeds: [42], keep_weights: true}
  hyp2former: {config: configs/shapes_ow/hyp2former_mnv2_long.yaml, seeds: [42], keep_weights: true}
order: [baseline_s42, hyp2former_s42]
tables:
  table5:
    title: "Table 5 on the 20,000-iteration pair: hierarchical regularization and semantic unknown mining"
    note: "Seed 42 only: a 20,000-iteration run takes about five hours on one core of the 2-core machine, so seeds
      43 and 44 of this schedule were not trained; the spread over seeds of the 5,000-iteration schedule is in
      ../paper_tables/tables.md."
    rows:
      - {label: "no hierarchy, all remaining", recipe: baseline, mining: all_remaining}
      - {label: "no hierarchy, all remaining, open-world threshold", recipe: baseline, mining: all_remaining,
         threshold: open_world}
      - {label: "hierarchy, all remaining", recipe: hyp2former, mining: all_remaining}
      - {label: "hierarchy, hierarchy mining", recipe: hyp2former, mining: hierarchy}
      - {label: "hierarchy, hierarchy mining, open-world threshold", recipe: hyp2former, mining: hierarchy,
         threshold: open_world}
      - {label: "hierarchy, hierarchy mining, K tuned", recipe: hyp2former, mining: hierarchy_tuned}
  extensions:
    title: "Opt-in extensions (not the paper's method) beside the paper's rows, on the 20,000-iteration pair"
    note: "Seed 42 only, as above. The extensions are off by default; each row's setting was chosen on
      val_open_tune (its trials are in runs/<run>/metrics.json, extension_tuning)."
    rows:
      - {label: "no hierarchy, all remaining (paper row)", recipe: baseline, mining: all_remaining}
      - {label: "extension: no hierarchy, all remaining + known-side rejection", recipe: baseline,
         mining: all_remaining, extension: known_rejection}
      - {label: "hierarchy, hierarchy mining (paper row)", recipe: hyp2former, mining: hierarchy}
      - {label: "extension: hierarchy mining + mask-quality term", recipe: hyp2former, mining: hierarchy,
         extension: mask_quality}
      - {label: "extension: hierarchy mining + known-side rejection", recipe: hyp2former, mining: hierarchy,
         extension: known_rejection}
