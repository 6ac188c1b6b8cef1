# Order matters only for readability: meson scans Fortran module dependencies itself.
srcs += files(
  'core/kinds.f90',
  'core/parallel_config.f90',
  'core/errors.f90',
  'core/strings.f90',
  'core/parameters.f90',
  'kernel/kernel.f90',
  'search/pair_list.f90',
  'search/sorting.f90',
  'search/direct_search.f90',
  'search/cell_list.f90',
  'search/position_code.f90',
  'search/neighbour_search.f90',
  'parallel/comm.f90',
  'parallel/domain.f90',
  'case/namelist_parser.f90',
  'case/case_type.f90',
  'case/group_reader.f90',
  'case/run_group.f90',
  'case/sph_group.f90',
  'case/wall_group.f90',
  'case/reference_group.f90',
  'case/particles_group.f90',
  'case/case_reader.f90',
  'state/particles.f90',
  'state/particle_fields.f90',
  'setup/particle_setup.f90',
  'density/density.f90',
  'boundaries/mirror_walls.f90',
  'boundaries/wall_particles.f90',
  'materials/stress_tensor.f90',
  'materials/material_traits.f90',
  'materials/ideal_gas.f90',
  'materials/elastic_solid.f90',
  'materials/von_mises.f90',
  'materials/krieg.f90',
  'materials/drucker_prager.f90',
  'materials/material_models.f90',
  'forces/linalg.f90',
  'forces/viscosity.f90',
  'forces/axisymmetric.f90',
  'forces/forces.f90',
  'forces/total_lagrangian.f90',
  'integrate/leapfrog.f90',
  'integrate/time_step.f90',
  'io/xdmf_writer.f90',
  'io/hdf5_arrays.f90',
  'io/restart_state.f90',
  'io/h5part_writer.f90',
  'solver/simulation.f90',
)

# The version module, from the project version (the one place it is written).
srcs += configure_file(input: 'core/version.f90.in', output: 'version.f90',
  configuration: {'VERSION': meson.project_version()})

# One implementation of module comm: MPI's, or the one-rank submodule of a build without MPI.
if mpi_dep.found()
  srcs += files('parallel/comm_mpi.f90')
else
  srcs += files('parallel/comm_serial.f90')
endif
