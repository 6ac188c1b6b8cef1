project('pysph-fortran', 'fortran', 'c',
  version: '0.1.0',
  license: 'MIT',
  meson_version: '>= 1.1.0',
  default_options: ['buildtype=release', 'warning_level=1', 'b_ndebug=if-release'])

fc = meson.get_compiler('fortran')
py = import('python').find_installation(pure: false)

# Release builds: -O3 with the instruction set of the machine that builds (safe: the wheel is
# built and run on the same machine). Debug builds trap invalid arithmetic and check bounds.
# -fno-semantic-interposition: the library is built position-independent (-fPIC) for the
# Python extension, and without it GCC may not inline a public module procedure into its own
# module ("function body can be overwritten at link time"), e.g. the artificial viscosity of
# the pair loop; nothing here relies on replacing a library symbol at load time.
fortran_args = ['-ffree-line-length-none']
if get_option('buildtype') == 'release'
  fortran_args += ['-O3', '-funroll-loops'] + fc.get_supported_arguments('-fno-semantic-interposition')
  if get_option('native')
    fortran_args += fc.get_supported_arguments('-march=native')
  endif
elif get_option('buildtype') == 'debug'
  fortran_args += ['-fcheck=all', '-ffpe-trap=invalid,zero,overflow', '-fbacktrace', '-g']
endif

deps = [dependency('hdf5', language: 'fortran')]
if get_option('openmp')
  deps += dependency('openmp', language: 'fortran')
endif
# MPI for runs across machines (-Dmpi=enabled|disabled|auto). Found through the compiler
# wrapper (mpifort --showme): Debian's pkg-config files for MPI do not lead to mpi_f08.mod.
mpi_dep = dependency('mpi', language: 'fortran', method: 'config-tool', required: get_option('mpi'))
if mpi_dep.found()
  deps += mpi_dep
endif

srcs = []
subdir('fortran/src')

sph_lib = static_library('pysph_fortran', srcs,
  fortran_args: fortran_args,
  dependencies: deps,
  pic: true)
sph_dep = declare_dependency(link_with: sph_lib, dependencies: deps)

executable('sphsim', 'fortran/app/sphsim.f90',
  fortran_args: fortran_args,
  dependencies: sph_dep,
  link_with: sph_lib,
  install: true)

subdir('fortran/api')
subdir('pysph_fortran')
