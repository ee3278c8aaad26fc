"""Session analysis (``chronos-analyze``): :mod:`.session` (a recording -> per-trial arrays),
:mod:`.metrics` (r and rho from three phase sources), :mod:`.stats` (exact Wilcoxon, z-tests,
ANOVA + Bonferroni), :mod:`.coupling` (the coupling estimate, a stand-in for the paper's cited
method), :mod:`.replication` (synthetic replications), :mod:`.report` (numbers, markdown,
figures), :mod:`.simulated_session` (a recording from a core simulation). See docs/analysis.md."""
