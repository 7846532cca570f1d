"""The synthetic lab (stage `simulate`).

scene (table frame, templates, layouts) → tasks (via-points per task) → motion (minimum-jerk,
time warp, tremor) → camera (stereo rig, DLC error model) and tracker (NDI error model) →
writers (real file formats); lab.simulate_lab / lab.write_lab tie them together, plot draws
reports/simulate.png.
"""
