!> The validated description of a case, as read from its namelist file. Nothing here is raw text:
!> models and methods are resolved to integer codes the solver selects on at run time.
module case_type
  use kinds, only: dp
  use kernel, only: kernel_cubic_spline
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
    integer :: dimension = 1
    character(len=:), allocatable :: geometry
    real(dp) :: t_end = 0.0_dp
    integer :: n_steps = 0
    real(dp) :: dt = 0.0_dp
    real(dp) :: cfl = 0.3_dp
    real(dp) :: dt_min = 0.0_dp
    real(dp) :: output_interval = 0.0_dp
    real(dp) :: progress_interval = 5.0_dp
    real(dp) :: rebalance_threshold = 0.1_dp   !< MPI: work imbalance that cuts the ranges again
    logical :: allow_unstable = .false.
    real(dp) :: gravity(3) = 0.0_dp
    logical :: axisymmetric = .false.   !< (r, z) rings; x(1) = r >= 0
    logical :: axis_mirror = .true.     !< axisymmetric: ghost rings mirrored across the axis
    real(dp) :: damping = 0.0_dp        !< 1/s, until damping_time (0 = always)
    real(dp) :: damping_time = 0.0_dp
    logical :: has_domain = .false.
    real(dp) :: domain_min(3) = 0.0_dp, domain_max(3) = 0.0_dp
  end type run_settings_t

  type :: sph_settings_t
    integer :: kernel = kernel_cubic_spline
    character(len=:), allocatable :: kernel_name
    integer :: density = density_summation
    type(search_settings_t) :: search
    logical :: search_check = .false.   !< compare every pair list with direct search
    real(dp) :: h_factor = 1.5_dp
    real(dp) :: alpha = 1.0_dp
    real(dp) :: beta = 1.0_dp
    real(dp) :: eta = 0.1_dp
    real(dp) :: xsph_epsilon = 0.0_dp
    logical :: viscosity_reconstruction = .false.   !< solids: viscosity on the limited midpoint reconstruction
    real(dp) :: artificial_stress = 0.0_dp
    real(dp) :: artificial_stress_exponent = 4.0_dp
    integer :: gradient_correction = correction_none
    integer :: formulation = formulation_updated
    integer :: density_filter_interval = 0
  end type sph_settings_t

  !> A rigid frictionless plane: particles see their mirror images across it.
  type :: wall_settings_t
    real(dp) :: point(3) = 0.0_dp
    real(dp) :: normal(3) = 0.0_dp    !< unit normal into the material
    logical :: symmetry = .false.     !< a symmetry plane (the axis): images always present
  end type wall_settings_t

  type :: generator_settings_t
    integer :: shape = shape_line
    integer :: material = 1            !< material id as written in the case
    integer :: material_index = 1      !< position in case%materials
    real(dp) :: x_min(3) = 0.0_dp, x_max(3) = 0.0_dp
    real(dp) :: centre(3) = 0.0_dp
    real(dp) :: radius = 0.0_dp, inner_radius = 0.0_dp, length = 0.0_dp
    character(len=:), allocatable :: file   !< shape 'file': path as resolved against the case file
    real(dp) :: spacing = 0.0_dp
    real(dp) :: offset = 0.5_dp
    real(dp) :: density = 0.0_dp
    real(dp) :: energy = 0.0_dp
    real(dp) :: velocity(3) = 0.0_dp
    real(dp) :: h = 0.0_dp
    logical :: fixed = .false.
    logical :: wall = .false.
    integer :: layers = 3                 !< segment: wall layers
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
