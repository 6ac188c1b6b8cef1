py.install_sources(
  '__init__.py',
  'advise.py',
  'case.py',
  'cli.py',
  'errors.py',
  'failures.py',
  'metrics.py',
  'plot.py',
  'results.py',
  'riemann.py',
  'simulation.py',
  'study.py',
  subdir: 'pysph_fortran')
