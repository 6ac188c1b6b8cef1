py.install_sources(
  '__init__.py',
  'case.py',
  'cli.py',
  'errors.py',
  'plot.py',
  'results.py',
  'riemann.py',
  'simulation.py',
  subdir: 'pysph_fortran')
