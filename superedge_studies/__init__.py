"""The research programs built on the library: each a resumable study of many main jobs or
navigation runs.

In: a config of its own (each module's ``get_config``; ``experiments/<program>.py`` is its entry
point) and the library's stages. Out: a work folder per program: ``campaign`` (the GPU-sized
results in one resumable run), ``nav_study`` (navigation over classifiers and seeds),
``on_policy`` (rounds of collection under SuperEdge), ``ablations`` (main-job variants),
``label_bound`` (the label-noise bound) and ``staged`` (the state tar that carries a program
between machines).
"""
