!> The validated description of a case, as read from its namelist file. Nothing here is raw text:
!> models and methods are resolved to integer codes the solver selects on at run time.
!> The defaults are the parameter table's (parameters), applied by the group readers: a field the
!> reader always sets has no initial value here; one read only where it applies (a wall's normal,
!> a segment's layers) starts at a neutral zero or false.
module case_type
  use kinds, only: dp
  use neighbour_search, only: search_settings_t
  use parameters, only: resolved_param_t
  use material_models, only: material_settings_t
  implicit none
  private
  public :: case_t, run_settings_t, sph_settings_t, material_settings_t, generator_settings_t
  public :: resolved_param_t
  public :: density_summation, density_continuity
  public :: correction_none, correction_linear, correction_quadratic
  public :: formulation_updated, formulation_total_lagrangian
  public :: wall_settings_t
  public :: shape_line, shape_rectangle, shape_box, shape_disc, shape_cylinder, shape_file, shape_segment

  integer, parameter :: density_summation = 1, density_continuity = 2
  integer, parameter :: correction_none = 0, correction_linear = 1, correction_quadratic = 2
  integer, parameter :: formulation_updated = 1, formulation_total_lagrangian = 2
  integer, parameter :: shape_line = 1, shape_rectangle = 2, shape_box = 3
  integer, parameter :: shape_disc = 4, shape_cylinder = 5, shape_file = 6, shape_segment = 7

  type :: run_settings_t
    character(len=:), allocatable :: name
    integer :: dimension
    character(len=:), allocatable :: geometry
    real(dp) :: t_end
    integer :: n_steps
    real(dp) :: dt
    real(dp) :: cfl
    real(dp) :: dt_min
    real(dp) :: output_interval
    real(dp) :: progress_interval
    real(dp) :: rebalance_threshold   !< MPI: work imbalance that cuts the ranges again
    logical :: allow_unstable
    real(dp) :: gravity(3)
    logical :: axisymmetric = .false.   !< (r, z) rings; x(1) = r >= 0
    logical :: axis_mirror = .false.    !< axisymmetric: ghost rings mirrored across the axis (read only then)
    real(dp) :: damping                 !< 1/s, until damping_time (0 = always)
    real(dp) :: damping_time
    logical :: has_domain = .false.
    real(dp) :: domain_min(3) = 0.0_dp, domain_max(3) = 0.0_dp
  end type run_settings_t

  type :: sph_settings_t
    integer :: kernel
    character(len=:), allocatable :: kernel_name
    integer :: density
    type(search_settings_t) :: search
    logical :: search_check   !< compare every pair list with direct search
    real(dp) :: h_factor
    real(dp) :: alpha
    real(dp) :: beta
    real(dp) :: eta
    real(dp) :: xsph_epsilon
    logical :: viscosity_reconstruction   !< solids: viscosity on the limited midpoint reconstruction
    real(dp) :: artificial_stress
    real(dp) :: artificial_stress_exponent
    integer :: gradient_correction
    integer :: formulation
    integer :: density_filter_interval
  end type sph_settings_t

  !> A rigid frictionless plane: particles see their mirror images across it.
  type :: wall_settings_t
    real(dp) :: point(3) = 0.0_dp
    real(dp) :: normal(3) = 0.0_dp    !< unit normal into the material
    logical :: symmetry = .false.     !< a symmetry plane (the axis): images always present
  end type wall_settings_t

  type :: generator_settings_t
    integer :: shape
    integer :: material                !< material id as written in the case
    integer :: material_index          !< position in case%materials
    real(dp) :: x_min(3) = 0.0_dp, x_max(3) = 0.0_dp
    real(dp) :: centre(3) = 0.0_dp
    real(dp) :: radius = 0.0_dp, inner_radius = 0.0_dp, length = 0.0_dp
    character(len=:), allocatable :: file   !< shape 'file': path as resolved against the case file
    real(dp) :: spacing
    real(dp) :: offset
    real(dp) :: density
    real(dp) :: energy
    real(dp) :: velocity(3)
    real(dp) :: h
    logical :: fixed
    logical :: wall
    integer :: layers = 0                 !< segment: wall layers (read only for segments)
    logical :: equal_mass = .false.       !< axisymmetric: equal ring masses (else a lattice)
    real(dp) :: wall_normal(3) = 0.0_dp   !< unit normal into the material
    real(dp) :: corner_normal(3) = 0.0_dp !< a convex corner block: its second face's normal; 0 = none
    real(dp) :: friction = 0.0_dp
    real(dp) :: open_time = 0.0_dp        !< 0 = never opens
    real(dp) :: reverse_time = 0.0_dp     !< 0 = never reverses
    real(dp) :: start_time = 0.0_dp       !< 0 = moves from the start
    real(dp) :: stop_time = 0.0_dp        !< 0 = never stops
    !> disc/cylinder walls: normals radially toward the axis (+1) or away from it (-1); 0 = wall_normal
    integer :: wall_facing = 0
    logical :: rings = .false.            !< disc/cylinder: concentric rings instead of a lattice
  end type generator_settings_t

  type :: case_t
    character(len=:), allocatable :: path
    character(len=:), allocatable :: text          !< the case file as read
    type(run_settings_t) :: run
    type(sph_settings_t) :: sph
    type(material_settings_t), allocatable :: materials(:)
    type(generator_settings_t), allocatable :: generators(:)
    type(wall_settings_t), allocatable :: walls(:)
    type(resolved_param_t), allocatable :: resolved(:)
  end type case_t

end module case_type
