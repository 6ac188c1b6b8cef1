!> The one table of case parameters: name, unit, default, allowed range or choices and help.
!> The case reader validates against it, `sphsim --describe` prints it and cases/README.md is
!> generated from it, so the reader, the help and the documentation cannot drift apart.
module parameters
  use kinds, only: dp
  use strings, only: to_text
  implicit none
  private
  public :: param_def_t, parameter_table, find_parameter, describe_parameters, known_groups, allowed_text
  public :: kind_real, kind_integer, kind_string, kind_logical, kind_real_vector, kind_real_list
  public :: resolved_param_t

  integer, parameter :: kind_real = 1
  integer, parameter :: kind_integer = 2
  integer, parameter :: kind_string = 3
  integer, parameter :: kind_logical = 4
  integer, parameter :: kind_real_vector = 5   !< one to three reals (x, y, z)
  integer, parameter :: kind_real_list = 6     !< a table column: two to 100 reals

  character(len=*), parameter :: known_groups = 'run|sph|material|particles|wall|reference'

  type :: param_def_t
    character(len=:), allocatable :: group
    character(len=:), allocatable :: name
    integer :: kind = kind_real
    character(len=:), allocatable :: unit
    character(len=:), allocatable :: default   !< as text; '' for a required parameter
    logical :: required = .false.
    logical :: has_lower = .false., has_upper = .false.
    logical :: lower_inclusive = .true., upper_inclusive = .true.
    real(dp) :: lower = 0.0_dp, upper = 0.0_dp
    character(len=:), allocatable :: choices   !< '|'-separated allowed strings; '' = any
    character(len=:), allocatable :: help
  end type param_def_t

  !> A parameter as resolved (given or defaulted), recorded in the results file.
  type :: resolved_param_t
    character(len=:), allocatable :: key     !< 'run.dimension', 'particles(2).spacing'
    integer :: kind = 0                      !< kind_*
    character(len=:), allocatable :: text    !< value for strings
    real(dp), allocatable :: values(:)       !< value(s) for numbers and logicals (1/0)
  end type resolved_param_t

contains

  !> Build one table entry. Bounds: `ge`/`le` inclusive, `gt`/`lt` exclusive.
  function entry(group, name, kind, unit, default, help, ge, gt, le, lt, choices, required) &
      result(def)
    character(len=*), intent(in) :: group, name, unit, default, help
    integer, intent(in) :: kind
    real(dp), intent(in), optional :: ge, gt, le, lt
    character(len=*), intent(in), optional :: choices
    logical, intent(in), optional :: required
    type(param_def_t) :: def

    def%group = group
    def%name = name
    def%kind = kind
    def%unit = unit
    def%default = default
    def%help = help
    def%choices = ''
    if (present(choices)) def%choices = choices
    if (present(required)) def%required = required
    if (present(ge)) then
      def%has_lower = .true.; def%lower = ge; def%lower_inclusive = .true.
    end if
    if (present(gt)) then
      def%has_lower = .true.; def%lower = gt; def%lower_inclusive = .false.
    end if
    if (present(le)) then
      def%has_upper = .true.; def%upper = le; def%upper_inclusive = .true.
    end if
    if (present(lt)) then
      def%has_upper = .true.; def%upper = lt; def%upper_inclusive = .false.
    end if
  end function entry

  !> The table itself. Add a parameter here and the reader, --describe and the docs know it.
  function parameter_table() result(table)
    type(param_def_t), allocatable :: table(:)

    table = [ &
      ! ---- &run: what is simulated and for how long
      entry('run', 'name', kind_string, '-', 'case', 'name of the case, stored in the results'), &
      entry('run', 'dimension', kind_integer, '-', '', 'number of space dimensions', &
            ge=1.0_dp, le=3.0_dp, required=.true.), &
      entry('run', 'geometry', kind_string, '-', 'cartesian', &
            'coordinate system; axisymmetric: 2D (r, z) with x = r >= 0, each particle a ring (continuity density)', &
            choices='cartesian|axisymmetric'), &
      entry('run', 'axis_mirror', kind_logical, '-', '.true.', &
            'axisymmetric: the axis r = 0 is a symmetry plane with mirrored ghost rings; .false. leaves &
            &the kernel cut off at the axis, which is known to fail (for stability studies)'), &
      entry('run', 't_end', kind_real, 's', '0', 'end time; 0 = limited by n_steps only', ge=0.0_dp), &
      entry('run', 'n_steps', kind_integer, '-', '0', 'number of time steps; 0 = limited by t_end only', &
            ge=0.0_dp), &
      entry('run', 'dt', kind_real, 's', '0', 'fixed time step; 0 = CFL-controlled time step', &
            ge=0.0_dp), &
      entry('run', 'cfl', kind_real, '-', '0.3', 'Courant number of the CFL time step', &
            gt=0.0_dp, le=1.0_dp), &
      entry('run', 'dt_min', kind_real, 's', '0', &
            'time step below which the run is declared collapsed; 0 = 1e-6 of the first step', &
            ge=0.0_dp), &
      entry('run', 'output_interval', kind_real, 's', '0', &
            'time between output frames; 0 = first and last frame only', ge=0.0_dp), &
      entry('run', 'gravity', kind_real_vector, 'm/s^2', '0', &
            'body force per unit mass on every free particle, e.g. 0, -9.81 in 2D'), &
      entry('run', 'domain_min', kind_real_vector, 'm', '', &
            'lower corner of the domain; particles leaving it are removed and counted (with domain_max)'), &
      entry('run', 'domain_max', kind_real_vector, 'm', '', &
            'upper corner of the domain (with domain_min); no domain = nothing is removed'), &
      entry('run', 'damping', kind_real, '1/s', '0', &
            'velocity damping c (a -= c v) to settle a body under load (dynamic relaxation); 0 = off', &
            ge=0.0_dp), &
      entry('run', 'damping_time', kind_real, 's', '0', &
            'damping acts until this time (e.g. while an outlet is closed); 0 = the whole run', ge=0.0_dp), &
      entry('run', 'allow_unstable', kind_logical, '-', '.false.', &
            'run a fixed dt above the stable (CFL) limit instead of refusing it, for stability studies'), &
      entry('run', 'progress_interval', kind_real, 's (wall)', '5', &
            'wall-clock seconds between progress lines of sphsim', gt=0.0_dp), &
      entry('run', 'rebalance_threshold', kind_real, '-', '0.1', &
            'MPI runs: at a global search the ranges of the particle order are cut again when the ' // &
            'busiest rank has more than this fraction above the mean work (pairs + particles)', ge=0.0_dp), &
      ! ---- &sph: the discretisation
      entry('sph', 'kernel', kind_string, '-', 'cubic_spline', 'smoothing kernel', &
            choices='cubic_spline|quintic_spline|wendland_c2'), &
      entry('sph', 'density', kind_string, '-', 'summation', &
            'density by kernel summation (Eq. 15) or the continuity equation (Eq. 14)', &
            choices='summation|continuity'), &
      entry('sph', 'search', kind_string, '-', 'direct', &
            'neighbour search: all pairs, cell-linked list, or the position code of the thesis', &
            choices='direct|cell_list|position_code'), &
      entry('sph', 'search_box', kind_real, 'h', '0', &
            'position code: box side in units of the largest h; 0 = the territory radius (kernel support + ' // &
            'search_skin), one box either way of a box (thesis: 1.5)', ge=0.0_dp, le=100.0_dp), &
      entry('sph', 'search_skin', kind_real, 'h', '0.3', &
            'position code: expansion h_t of the territory in units of the largest h', gt=0.0_dp, le=10.0_dp), &
      entry('sph', 'search_sort', kind_string, '-', 'auto', &
            'position code: re-sort by insertion, radix, or insertion falling back to radix', &
            choices='auto|insertion|radix'), &
      entry('sph', 'search_check', kind_logical, '-', '.false.', &
            'compare every pair list with direct search and stop on any difference (slow; for testing)'), &
      entry('sph', 'h_factor', kind_real, '-', '1.5', &
            'smoothing length / particle spacing, for generators that do not set h', gt=0.0_dp, le=10.0_dp), &
      entry('sph', 'alpha', kind_real, '-', '1', 'Monaghan artificial viscosity: linear term', ge=0.0_dp), &
      entry('sph', 'beta', kind_real, '-', '1', 'Monaghan artificial viscosity: quadratic term', ge=0.0_dp), &
      entry('sph', 'density_filter_interval', kind_integer, '-', '0', &
            'continuity: every this many steps the density is re-initialised by the Shepard-normalised &
            &kernel sum (Colagrossi & Landrini 2003), which removes the drift of the continuity density &
            &in splashing flows; 0 = never', ge=0.0_dp), &
      entry('sph', 'eta', kind_real, '-', '0.1', &
            'artificial viscosity singularity guard, as a fraction of h', gt=0.0_dp, le=1.0_dp), &
      entry('sph', 'artificial_stress', kind_real, '-', '0', &
            'Monaghan (2000) artificial stress factor epsilon against the tensile instability; 0 = off', &
            ge=0.0_dp, le=1.0_dp), &
      entry('sph', 'artificial_stress_exponent', kind_real, '-', '4', &
            'exponent n of f_ij = W_ij / W(spacing) in the artificial stress', gt=0.0_dp, le=16.0_dp), &
      entry('sph', 'formulation', kind_string, '-', 'updated', &
            'solids: updated Lagrangian (the kernel moves with the particles, the thesis) or total &
            &Lagrangian (sums and kernel gradients of the initial configuration, corrected linearly or, &
            &with gradient_correction = quadratic, quadratically; St. Venant-Kirchhoff stress; elastic &
            &material only, no walls; no tensile instability, so no artificial stress; density rho0 / det F)', &
            choices='updated|total_lagrangian'), &
      entry('sph', 'gradient_correction', kind_string, '-', 'none', &
            'solids: kernel-gradient correction of the velocity gradient and the momentum equation, &
            &exact for linear fields (Randles & Libersky 1996; Bonet & Lok 1999) or for quadratic ones &
            &(kernel-weighted least squares), also where a free surface cuts the support', &
            choices='none|linear|quadratic'), &
      entry('sph', 'xsph_epsilon', kind_real, '-', '0', 'XSPH velocity smoothing factor (Monaghan 1989)', &
            ge=0.0_dp, le=1.0_dp), &
      entry('sph', 'viscosity_reconstruction', kind_logical, '-', '.false.', &
            'solids: the artificial viscosity acts on the pair velocity difference left after a &
            &slope-limited linear reconstruction to the pair midpoint (Frontiere, Raskin & Owen 2017; &
            &Rosswog 2020): nil in a linear velocity field (a steady shear flow), full on particle-scale &
            &noise'), &
      ! ---- &material: one group per material
      entry('material', 'id', kind_integer, '-', '', 'material number, referenced by &particles', &
            ge=1.0_dp, le=1000.0_dp, required=.true.), &
      entry('material', 'model', kind_string, '-', '', &
            'constitutive model: ideal gas; elastic solid; elastic-perfectly-plastic von Mises solid; ' // &
            'Drucker-Prager granular solid; Krieg soil/concrete model (pellets)', &
            choices='ideal_gas|elastic|von_mises|drucker_prager|krieg', required=.true.), &
      entry('material', 'gamma', kind_real, '-', '1.4', 'ideal_gas: ratio of specific heats', &
            gt=1.0_dp, le=10.0_dp), &
      entry('material', 'reference_density', kind_real, 'kg/m^3', '', &
            'solids: density at zero pressure rho0, in p = K (rho/rho0 - 1) (required for solids)', gt=0.0_dp), &
      entry('material', 'bulk_modulus', kind_real, 'Pa', '', &
            'solids: bulk modulus K (give K and G, or youngs_modulus and poisson_ratio)', gt=0.0_dp), &
      entry('material', 'shear_modulus', kind_real, 'Pa', '', 'solids: shear modulus G', gt=0.0_dp), &
      entry('material', 'youngs_modulus', kind_real, 'Pa', '', 'solids: Young''s modulus E', gt=0.0_dp), &
      entry('material', 'poisson_ratio', kind_real, '-', '', 'solids: Poisson''s ratio nu', &
            gt=-1.0_dp, lt=0.5_dp), &
      entry('material', 'yield_stress', kind_real, 'Pa', '', 'von_mises: yield stress sigma_y (required)', &
            gt=0.0_dp), &
      entry('material', 'friction_angle', kind_real, 'deg', '', &
            'drucker_prager: friction angle phi; alpha, k from phi and cohesion by the plane-strain fit', &
            ge=0.0_dp, lt=90.0_dp), &
      entry('material', 'cohesion', kind_real, 'Pa', '0', 'drucker_prager: cohesion c (with friction_angle)', &
            ge=0.0_dp), &
      entry('material', 'dilatancy_angle', kind_real, 'deg', '0', &
            'drucker_prager: dilatancy angle psi (plastic potential; 0 = no plastic volume change)', &
            ge=0.0_dp, lt=90.0_dp), &
      entry('material', 'tension_cracking', kind_logical, '-', '.true.', &
            'drucker_prager: a state past the apex of the cone cracks (pressure back to the apex, no &
            &deviator; Bui et al. 2008); .false. keeps its tension and only zeroes the deviator, which &
            &is known to fail (for stability studies)'), &
      entry('material', 'dp_alpha', kind_real, '-', '', &
            'drucker_prager: alpha of f = sqrt(J2) + alpha I1 - k, given directly (with dp_k)', ge=0.0_dp), &
      entry('material', 'dp_k', kind_real, 'Pa', '', 'drucker_prager: k, given directly (with dp_alpha)', &
            ge=0.0_dp), &
      entry('material', 'separation_density', kind_real, 'kg/m^3', '0', &
            'drucker_prager, krieg: below this density a particle has lost contact with its neighbours &
            &(a loosened stream in free fall) and carries no stress; 0 = never', ge=0.0_dp), &
      entry('material', 'yield_a0', kind_real, 'Pa^2', '', &
            'krieg: a0 of the yield surface J2 = a0 + a1 p + a2 p^2 (or give yield_pressure, yield_curve)'), &
      entry('material', 'yield_a1', kind_real, 'Pa', '0', 'krieg: a1 of J2 = a0 + a1 p + a2 p^2'), &
      entry('material', 'yield_a2', kind_real, '-', '0', 'krieg: a2 of J2 = a0 + a1 p + a2 p^2'), &
      entry('material', 'yield_pressure', kind_real_list, 'Pa', '', &
            'krieg: pressures of a tabulated von Mises yield stress (increasing; with yield_curve)'), &
      entry('material', 'yield_curve', kind_real_list, 'Pa', '', &
            'krieg: von Mises yield stress at each yield_pressure (piecewise linear, >= 0)'), &
      entry('material', 'loading_strain', kind_real_list, '-', '', &
            'krieg: volumetric strains -ln(V/V0) of the loading curve (increasing, from 0; required)'), &
      entry('material', 'loading_pressure', kind_real_list, 'Pa', '', &
            'krieg: pressure at each loading_strain (increasing; required); unloading uses bulk_modulus'), &
      entry('material', 'pressure_cutoff', kind_real, 'Pa', '0', &
            'krieg: tension cut-off; below it p = cut-off and the deviator is zeroed', le=0.0_dp), &
      ! ---- &particles: one group per particle generator
      entry('particles', 'shape', kind_string, '-', '', &
            'generator: a lattice filling x_min..x_max (line 1D, rectangle 2D, box 3D), a disc or ' // &
            'annulus around centre (2D), a cylinder along z (3D), positions read from a file, or ' // &
            '(walls, 2D) layers of wall particles along the segment from x_min to x_max', &
            choices='line|rectangle|box|disc|cylinder|file|segment', required=.true.), &
      entry('particles', 'material', kind_integer, '-', '1', 'material id of the particles', &
            ge=1.0_dp, le=1000.0_dp), &
      entry('particles', 'x_min', kind_real_vector, 'm', '', &
            'line/rectangle/box: lower corner of the filled region; segment: its first end (required there)'), &
      entry('particles', 'x_max', kind_real_vector, 'm', '', &
            'line/rectangle/box: upper corner of the filled region; segment: its second end (required there)'), &
      entry('particles', 'centre', kind_real_vector, 'm', '0', &
            'disc: centre; cylinder: centre of the bottom face'), &
      entry('particles', 'radius', kind_real, 'm', '', 'disc/cylinder: outer radius (required there)', &
            gt=0.0_dp), &
      entry('particles', 'inner_radius', kind_real, 'm', '0', &
            'disc/cylinder: inner radius, for rings and tubes', ge=0.0_dp), &
      entry('particles', 'length', kind_real, 'm', '', 'cylinder: length along z (required there)', &
            gt=0.0_dp), &
      entry('particles', 'file', kind_string, '-', '', &
            'file: text file of positions, one particle a line (x [y [z]], then optionally the ' // &
            'velocity components); relative to the case file; # starts a comment'), &
      entry('particles', 'spacing', kind_real, 'm', '', 'lattice spacing', gt=0.0_dp, required=.true.), &
      entry('particles', 'offset', kind_real, '-', '0.5', &
            'lattice offset from x_min in spacings: 0.5 centres particles in their cells, 0 puts one on x_min', &
            ge=0.0_dp, lt=1.0_dp), &
      entry('particles', 'density', kind_real, 'kg/m^d', '', 'initial density; mass = density * spacing^d', &
            gt=0.0_dp, required=.true.), &
      entry('particles', 'energy', kind_real, 'J/kg', '0', 'initial specific internal energy', ge=0.0_dp), &
      entry('particles', 'velocity', kind_real_vector, 'm/s', '0', 'initial velocity'), &
      entry('particles', 'h', kind_real, 'm', '0', 'smoothing length; 0 = h_factor * spacing', ge=0.0_dp), &
      entry('particles', 'fixed', kind_logical, '-', '.false.', &
            'particles held in place (a clamp): velocity zero, stress still evolves'), &
      entry('particles', 'layout', kind_string, '-', 'lattice', &
            'disc or cylinder: a square (cubic) lattice cut at the radius, or concentric rings of equal ' // &
            'arc spacing (a round surface without steps: use it for round walls and what they hold)', &
            choices='lattice|rings'), &
      entry('particles', 'ring_mass', kind_string, '-', 'lattice', &
            'axisymmetric: a uniform lattice with ring mass ~ r (exact for uniform stress, also at the ' // &
            'axis), or equal ring masses, the thesis''s layout (spacing ~ r^(-1/2), `spacing` that of ' // &
            'the outermost column; uniform stress leaves errors of order the kernel sum there)', &
            choices='equal|lattice'), &
      entry('particles', 'wall', kind_logical, '-', '.false.', &
            'virtual wall particles: move at the given velocity; stress and density extrapolated from the ' // &
            'material beside them (Adami et al. 2012); give several layers to fill the kernel support'), &
      entry('particles', 'layers', kind_integer, '-', '3', &
            'segment: layers of wall particles behind the segment (against wall_normal)', ge=1.0_dp, le=20.0_dp), &
      entry('particles', 'wall_normal', kind_real_vector, '-', '', &
            'wall: normal of the wall pointing into the material (any length; required for walls)'), &
      entry('particles', 'corner_normal', kind_real_vector, '-', '', &
            'wall, rectangle or box: the block is a convex corner (an edge in 3D) between the face of ' // &
            'wall_normal and the face of this normal; each material particle is pushed from the ' // &
            'nearest point of the corner: along a face''s normal beside that face, from the edge ' // &
            'beyond both (any length; not parallel to wall_normal)'), &
      entry('particles', 'friction', kind_real, '-', '0', &
            'wall: Coulomb friction coefficient mu; tangential traction <= mu * normal traction', &
            ge=0.0_dp, le=100.0_dp), &
      entry('particles', 'open_time', kind_real, 's', '0', &
            'wall: time at which these wall particles are removed (an outlet opens); 0 = never', ge=0.0_dp), &
      entry('particles', 'reverse_time', kind_real, 's', '0', &
            'wall: time at which the wall velocity reverses (a piston that loads, then unloads); 0 = never', &
            ge=0.0_dp), &
      entry('particles', 'start_time', kind_real, 's', '0', &
            'wall: the wall rests until this time, then moves at its velocity (a second loading stage)', &
            ge=0.0_dp), &
      entry('particles', 'stop_time', kind_real, 's', '0', &
            'wall: time from which the wall rests (a motion during settling only: a silo wall slid ' // &
            'past its fill to mobilise the wall friction); after start_time and reverse_time; 0 = never', &
            ge=0.0_dp), &
      entry('particles', 'wall_facing', kind_string, '-', '', &
            'disc or cylinder wall (layout rings): each particle''s normal points radially toward the ' // &
            'axis (material inside: a silo, a die) or away from it (material outside: a pillar); ' // &
            'instead of wall_normal', &
            choices='axis|away'), &
      ! ---- &wall: rigid frictionless planes, one group per wall
      entry('wall', 'point', kind_real_vector, 'm', '0', 'a point on the wall plane'), &
      entry('wall', 'normal', kind_real_vector, '-', '', &
            'normal of the plane, pointing into the material (any length)', required=.true.), &
      ! ---- &reference: what the case is checked against (at most one group). The solver only
      ! validates and records it; the studies (pysph-fortran study) compute the metric.
      entry('reference', 'metric', kind_string, '-', '', &
            'error metric: L1 density error against the exact Riemann solution, period of the tip &
            &displacement, final length / initial length along the impact axis, run-out of a &
            &collapsed column / its initial width, final height at the wall / initial height', &
            choices='riemann_l1|tip_period|length_ratio|runout_ratio|height_ratio', required=.true.), &
      entry('reference', 'value', kind_real, 'metric', '0', &
            'reference value of a scalar metric (the error is |measured / value - 1|); &
            &not used by riemann_l1, whose reference is the exact solution', gt=0.0_dp), &
      entry('reference', 'window', kind_real_vector, 'm', '', &
            'riemann_l1: the interval x_min, x_max over which the L1 error is averaged'), &
      entry('reference', 'source', kind_string, '-', '', 'where the reference comes from (free text)') &
    ]
  end function parameter_table

  !> Index of a parameter in the table, 0 when the group has no such parameter.
  pure function find_parameter(table, group, name) result(index)
    type(param_def_t), intent(in) :: table(:)
    character(len=*), intent(in) :: group, name
    integer :: index
    integer :: k

    index = 0
    do k = 1, size(table)
      if (table(k)%group == group .and. table(k)%name == name) then
        index = k
        return
      end if
    end do
  end function find_parameter

  !> Allowed range or choices of a parameter, as text for messages and documentation.
  function allowed_text(def) result(text)
    type(param_def_t), intent(in) :: def
    character(len=:), allocatable :: text

    select case (def%kind)
    case (kind_string)
      if (len(def%choices) > 0) then
        text = "one of '" // replace_bars(def%choices) // "'"
      else
        text = 'any text'
      end if
    case (kind_logical)
      text = '.true. or .false.'
    case default
      text = ''
      if (def%has_lower) then
        text = trim(merge('>=', '> ', def%lower_inclusive)) // ' ' // to_text(def%lower)
      end if
      if (def%has_upper) then
        if (len(text) > 0) text = text // ' and '
        text = text // trim(merge('<=', '< ', def%upper_inclusive)) // ' ' // to_text(def%upper)
      end if
      if (def%kind == kind_real_vector) then
        text = '1 to 3 numbers'
      else if (def%kind == kind_real_list) then
        text = '2 to 100 numbers'
      else if (len(text) == 0) then
        text = 'any number'
      end if
      if (def%kind == kind_integer) text = 'integer ' // text
    end select
  end function allowed_text

  function replace_bars(choices) result(text)
    character(len=*), intent(in) :: choices
    character(len=:), allocatable :: text
    integer :: k

    text = ''
    do k = 1, len(choices)
      if (choices(k:k) == '|') then
        text = text // "', '"
      else
        text = text // choices(k:k)
      end if
    end do
  end function replace_bars

  !> Write the table to a unit, as plain text (`--describe`) or as Markdown (cases/README.md).
  subroutine describe_parameters(unit, markdown)
    integer, intent(in) :: unit
    logical, intent(in) :: markdown
    type(param_def_t), allocatable :: table(:)
    character(len=:), allocatable :: current, default
    integer :: k

    table = parameter_table()
    current = ''
    if (markdown) then
      write (unit, '(a)') '# Case file reference'
      write (unit, '(a)') ''
      write (unit, '(a)') 'Generated by `sphsim --describe --markdown` from the parameter table in'
      write (unit, '(a)') '`fortran/src/core/parameters.f90`; do not edit by hand.'
      write (unit, '(a)') ''
      write (unit, '(a)') 'A case is a Fortran namelist file. `&run` and `&sph` appear at most once;'
      write (unit, '(a)') '`&material`, `&particles` and `&wall` may repeat, one group per material,'
      write (unit, '(a)') 'generator or wall.'
      write (unit, '(a)') 'Vectors (`x_min`, `velocity`, ...) take as many components as the dimension.'
    end if
    do k = 1, size(table)
      if (table(k)%group /= current) then
        current = table(k)%group
        if (markdown) then
          write (unit, '(a)') ''
          write (unit, '(a)') '## &' // current
          write (unit, '(a)') ''
          write (unit, '(a)') '| name | unit | default | allowed | description |'
          write (unit, '(a)') '|---|---|---|---|---|'
        else
          write (unit, '(a)') ''
          write (unit, '(a)') '&' // current
        end if
      end if
      default = table(k)%default
      if (table(k)%kind == kind_string .and. len(default) > 0) default = "'" // default // "'"
      if (len(default) == 0) default = '(none)'
      if (table(k)%required) default = '(required)'
      if (markdown) then
        write (unit, '(a)') '| `' // table(k)%name // '` | ' // table(k)%unit // ' | ' // default // &
          ' | ' // allowed_text(table(k)) // ' | ' // table(k)%help // ' |'
      else
        write (unit, '(a)') '  ' // padded(table(k)%name, 28) // padded(table(k)%unit, 10) // &
          padded(default, 14) // table(k)%help
        write (unit, '(a)') repeat(' ', 54) // 'allowed: ' // allowed_text(table(k))
      end if
    end do
  end subroutine describe_parameters

  !> text followed by blanks up to `width`, and always at least two.
  function padded(text, width) result(out)
    character(len=*), intent(in) :: text
    integer, intent(in) :: width
    character(len=:), allocatable :: out
    out = text // repeat(' ', max(2, width - len(text)))
  end function padded

end module parameters
