!> The one list of particle fields. Every per-particle array of `particles_t` is described here
!> once: its name, unit, shape, which particle sets have it, and whether it is written to the
!> frames, read by a pair pass (a halo field), or kept for a restart. Allocation, reordering,
!> removal, the frame field list, the unknown-field message and the restart record all walk this
!> table, so a new field is one entry here and one line in `visit_field`.
!>
!> Code that needs the arrays themselves implements a `field_visitor_t`: `visit_fields` hands it
!> each allocatable array with its table entry (the visitor pattern keeps the one `select case`
!> that maps an entry to its array in one place).
module particle_fields
  use kinds, only: dp
  use particles, only: particles_t, type_real
  implicit none
  private
  public :: field_info_t, field_visitor_t, particle_field_table, visit_field, visit_fields, field_present
  public :: allocate_particles, reorder_particles, keep_particles, output_names, integer_output_names
  public :: find_component, readable_names
  public :: allocate_like, particle_width, pack_particles, unpack_particles, field_selection
  public :: shape_dim, shape_history, rule_all, rule_dim, rule_stress
  public :: group_always, group_strength, group_artificial, group_corrected, group_volumetric, group_walls

  ! Which particle sets have a field (particles_t's explicit flags).
  integer, parameter :: group_always = 1, group_strength = 2, group_artificial = 3, group_corrected = 4, &
    group_volumetric = 5, group_walls = 6
  ! Leading extents that are not fixed numbers: the space dimension, the material history size.
  integer, parameter :: shape_dim = -1, shape_history = -2
  ! How many of a field's component names a dimension uses: all, the first dim, or the stress
  ! components a dimension has (1D xx; 2D xx yy zz xy; 3D all six).
  integer, parameter :: rule_all = 1, rule_dim = 2, rule_stress = 3
  integer, parameter :: stress_components(3) = [1, 4, 6]

  type :: field_info_t
    character(len=24) :: name = ''        !< the particles_t component
    character(len=64) :: components = '' !< names of its components in frames and the API ('' none)
    character(len=12) :: unit = '-'
    integer :: rank = 1                    !< of the array, the particle index last
    integer :: lead(2) = 1                 !< leading extents (or shape_dim, shape_history)
    integer :: rule = rule_all
    integer :: group = group_always
    logical :: is_integer = .false.
    logical :: output = .false.            !< written to every frame
    logical :: halo = .false.              !< read by a pair pass for the neighbours
    logical :: restart = .true.            !< part of the state a restart continues from
    logical :: derived = .false.           !< computed for output from stored fields, not stored
  end type field_info_t

  !> Receives each field's array; the defaults do nothing, so a visitor overrides the ranks it
  !> handles.
  type :: field_visitor_t
  contains
    procedure :: real1 => ignore_real1
    procedure :: real2 => ignore_real2
    procedure :: real3 => ignore_real3
    procedure :: int1 => ignore_int1
  end type field_visitor_t

  integer, parameter :: f_x = 1, f_v = 2, f_rho = 3, f_p = 4, f_e = 5, f_h = 6, f_mass = 7, f_c = 8, &
    f_wall_force = 9, f_stress = 10, f_von_mises = 11, f_plastic_strain = 12, f_volume_strain = 13, &
    f_id = 14, f_ptype = 15, f_material = 16, f_a = 17, f_v_half = 18, f_x_dot = 19, f_e_half = 20, &
    f_rho_half = 21, f_de = 22, f_drho = 23, f_hoop_factor = 24, f_spacing = 25, f_stress_half = 26, &
    f_stress_rate = 27, f_grad_v = 28, f_grad_correction = 29, f_correction_order = 30, f_artificial = 31, &
    f_history = 32, f_volume_strain_half = 33, f_volume_strain_rate = 34, f_wall_normal = 35, &
    f_corner_normal = 36, f_corner_offset = 37, f_wall_friction = 38, f_wall_open_time = 39, &
    f_wall_reverse_time = 40, f_wall_start_time = 41, f_wall_start_velocity = 42, f_wall_stop_time = 43, &
    f_contact_force = 44, f_contact_normal = 45, f_contact_friction = 46, f_contact_velocity = 47

  ! The table, in frame order (the fields of a frame are the output entries in this order).
  type(field_info_t), parameter :: table(47) = [ &
    field_info_t(name='x', components='x y z', unit='m', rank=2, lead=[shape_dim, 1], rule=rule_dim, &
                 output=.true., halo=.true.), &
    field_info_t(name='v', components='vx vy vz', unit='m/s', rank=2, lead=[shape_dim, 1], rule=rule_dim, &
                 output=.true., halo=.true.), &
    ! rings store eta = 2 pi r rho; frames hold the mass density (particles: true_density)
    field_info_t(name='rho', components='rho', unit='kg/m3', output=.true., halo=.true.), &
    field_info_t(name='p', components='p', unit='Pa', output=.true., halo=.true.), &
    field_info_t(name='e', components='e', unit='J/kg', output=.true., halo=.true.), &
    field_info_t(name='h', components='h', unit='m', output=.true., halo=.true.), &
    field_info_t(name='mass', components='mass', unit='kg', output=.true., halo=.true.), &
    field_info_t(name='c', components='c', unit='m/s', output=.true., halo=.true.), &
    ! the wall's normal push on a material particle: contact_force (per unit mass) times mass
    field_info_t(name='wall_force', components='wall_force', unit='N', group=group_walls, output=.true., &
                 restart=.false., derived=.true.), &
    field_info_t(name='stress', components='sxx syy szz sxy syz szx', unit='Pa', rank=2, lead=[6, 1], &
                 rule=rule_stress, group=group_strength, output=.true., halo=.true.), &
    field_info_t(name='von_mises', components='von_mises', unit='Pa', group=group_strength, output=.true., &
                 restart=.false., derived=.true.), &
    field_info_t(name='plastic_strain', components='plastic_strain', group=group_strength, output=.true.), &
    field_info_t(name='volume_strain', components='volume_strain', group=group_volumetric, output=.true.), &
    field_info_t(name='id', components='id', is_integer=.true., output=.true., halo=.true.), &
    field_info_t(name='ptype', components='type', is_integer=.true., output=.true., halo=.true.), &
    ! frames hold the case's material id; particles index the case's material list
    field_info_t(name='material', components='material', is_integer=.true., output=.true., halo=.true.), &
    field_info_t(name='a', components='ax ay az', unit='m/s2', rank=2, lead=[shape_dim, 1], rule=rule_dim), &
    field_info_t(name='v_half', unit='m/s', rank=2, lead=[shape_dim, 1]), &
    field_info_t(name='x_dot', unit='m/s', rank=2, lead=[shape_dim, 1], halo=.true.), &
    field_info_t(name='e_half', unit='J/kg'), &
    field_info_t(name='rho_half', unit='kg/m3'), &
    field_info_t(name='de', unit='W/kg'), &
    field_info_t(name='drho', unit='kg/m3/s'), &
    field_info_t(name='hoop_factor', halo=.true.), &
    field_info_t(name='spacing', unit='m', halo=.true.), &
    field_info_t(name='stress_half', unit='Pa', rank=2, lead=[6, 1], group=group_strength), &
    field_info_t(name='stress_rate', unit='Pa/s', rank=2, lead=[6, 1], group=group_strength), &
    ! L_ab = dv_a/dx_b, named in storage order (a fastest); readable, not written to frames
    field_info_t(name='grad_v', components='dvx_dx dvy_dx dvz_dx dvx_dy dvy_dy dvz_dy dvx_dz dvy_dz dvz_dz', &
                 unit='1/s', rank=3, lead=[3, 3], group=group_strength, halo=.true.), &
    field_info_t(name='grad_correction', rank=3, lead=[3, 9], group=group_corrected, halo=.true.), &
    field_info_t(name='correction_order', is_integer=.true., group=group_corrected, halo=.true.), &
    field_info_t(name='artificial', unit='Pa', rank=2, lead=[6, 1], group=group_artificial, halo=.true.), &
    field_info_t(name='history', rank=2, lead=[shape_history, 1]), &
    field_info_t(name='volume_strain_half', group=group_volumetric), &
    field_info_t(name='volume_strain_rate', unit='1/s', group=group_volumetric), &
    field_info_t(name='wall_normal', rank=2, lead=[shape_dim, 1], group=group_walls, halo=.true.), &
    field_info_t(name='corner_normal', rank=2, lead=[shape_dim, 1], group=group_walls, halo=.true.), &
    field_info_t(name='corner_offset', unit='m', rank=2, lead=[shape_dim, 1], group=group_walls, halo=.true.), &
    field_info_t(name='wall_friction', group=group_walls, halo=.true.), &
    field_info_t(name='wall_open_time', unit='s', group=group_walls), &
    field_info_t(name='wall_reverse_time', unit='s', group=group_walls), &
    field_info_t(name='wall_start_time', unit='s', group=group_walls), &
    field_info_t(name='wall_start_velocity', unit='m/s', rank=2, lead=[shape_dim, 1], group=group_walls), &
    field_info_t(name='wall_stop_time', unit='s', group=group_walls), &
    field_info_t(name='contact_force', unit='m/s2', group=group_walls), &
    field_info_t(name='contact_normal', rank=2, lead=[shape_dim, 1], group=group_walls), &
    field_info_t(name='contact_friction', group=group_walls), &
    field_info_t(name='contact_velocity', unit='m/s', rank=2, lead=[shape_dim, 1], group=group_walls) &
  ]

  !> Fills every element of a field with its initial value.
  type, extends(field_visitor_t) :: allocator_t
    integer :: n = 0, dim = 1, n_history = 0
    logical :: has(6) = .true.   !< group_present of each group
  contains
    procedure :: real1 => allocate_real1
    procedure :: real2 => allocate_real2
    procedure :: real3 => allocate_real3
    procedure :: int1 => allocate_int1
  end type allocator_t

  !> Puts old particle order(k) in place k.
  type, extends(field_visitor_t) :: reorderer_t
    integer, allocatable :: order(:)
  contains
    procedure :: real1 => reorder_real1
    procedure :: real2 => reorder_real2
    procedure :: real3 => reorder_real3
    procedure :: int1 => reorder_int1
  end type reorderer_t

  !> Copies listed particles' values of every field into a flat buffer, field by field (the
  !> halo exchange and the migration of an MPI run; integers travel exactly as reals).
  type, extends(field_visitor_t) :: packer_t
    integer, allocatable :: list(:)
    real(dp), allocatable :: buffer(:)
    integer :: used = 0
  contains
    procedure :: real1 => pack_real1
    procedure :: real2 => pack_real2
    procedure :: real3 => pack_real3
    procedure :: int1 => pack_int1
  end type packer_t

  !> Writes a packed buffer's values into particles first..first+count-1, or into the places
  !> `list` when it is given.
  type, extends(field_visitor_t) :: unpacker_t
    integer :: first = 1, count = 0
    integer, allocatable :: list(:)
    real(dp), allocatable :: buffer(:)
    integer :: used = 0
  contains
    procedure :: real1 => unpack_real1
    procedure :: real2 => unpack_real2
    procedure :: real3 => unpack_real3
    procedure :: int1 => unpack_int1
  end type unpacker_t

  !> Counts the values one particle has over every field.
  type, extends(field_visitor_t) :: width_counter_t
    integer :: width = 0
  contains
    procedure :: real1 => width_real1
    procedure :: real2 => width_real2
    procedure :: real3 => width_real3
    procedure :: int1 => width_int1
  end type width_counter_t

contains

  !> A copy of the table (for the API and the output layers).
  function particle_field_table() result(fields)
    type(field_info_t), allocatable :: fields(:)
    fields = table
  end function particle_field_table

  !> Whether particle set `p` stores (or, for a derived field, can compute) field `info`.
  pure logical function field_present(p, info)
    type(particles_t), intent(in) :: p
    type(field_info_t), intent(in) :: info

    field_present = group_present(p, info%group)
  end function field_present

  pure logical function group_present(p, group) result(present_)
    type(particles_t), intent(in) :: p
    integer, intent(in) :: group

    select case (group)
    case (group_strength)
      present_ = p%strength
    case (group_artificial)
      present_ = p%artificial_stress
    case (group_corrected)
      present_ = p%corrected
    case (group_volumetric)
      present_ = p%volumetric
    case (group_walls)
      present_ = p%has_walls
    case default
      present_ = .true.
    end select
  end function group_present

  !> Hand field k's array to the visitor: the one place that maps a table entry to its array.
  subroutine visit_field(p, k, visitor)
    type(particles_t), intent(inout) :: p
    integer, intent(in) :: k
    class(field_visitor_t), intent(inout) :: visitor

    associate (info => table(k))
      select case (k)
      case (f_x); call visitor%real2(info, p%x)
      case (f_v); call visitor%real2(info, p%v)
      case (f_rho); call visitor%real1(info, p%rho)
      case (f_p); call visitor%real1(info, p%p)
      case (f_e); call visitor%real1(info, p%e)
      case (f_h); call visitor%real1(info, p%h)
      case (f_mass); call visitor%real1(info, p%mass)
      case (f_c); call visitor%real1(info, p%c)
      case (f_stress); call visitor%real2(info, p%stress)
      case (f_plastic_strain); call visitor%real1(info, p%plastic_strain)
      case (f_volume_strain); call visitor%real1(info, p%volume_strain)
      case (f_id); call visitor%int1(info, p%id)
      case (f_ptype); call visitor%int1(info, p%ptype)
      case (f_material); call visitor%int1(info, p%material)
      case (f_a); call visitor%real2(info, p%a)
      case (f_v_half); call visitor%real2(info, p%v_half)
      case (f_x_dot); call visitor%real2(info, p%x_dot)
      case (f_e_half); call visitor%real1(info, p%e_half)
      case (f_rho_half); call visitor%real1(info, p%rho_half)
      case (f_de); call visitor%real1(info, p%de)
      case (f_drho); call visitor%real1(info, p%drho)
      case (f_hoop_factor); call visitor%real1(info, p%hoop_factor)
      case (f_spacing); call visitor%real1(info, p%spacing)
      case (f_stress_half); call visitor%real2(info, p%stress_half)
      case (f_stress_rate); call visitor%real2(info, p%stress_rate)
      case (f_grad_v); call visitor%real3(info, p%grad_v)
      case (f_grad_correction); call visitor%real3(info, p%grad_correction)
      case (f_correction_order); call visitor%int1(info, p%correction_order)
      case (f_artificial); call visitor%real2(info, p%artificial)
      case (f_history); call visitor%real2(info, p%history)
      case (f_volume_strain_half); call visitor%real1(info, p%volume_strain_half)
      case (f_volume_strain_rate); call visitor%real1(info, p%volume_strain_rate)
      case (f_wall_normal); call visitor%real2(info, p%wall_normal)
      case (f_corner_normal); call visitor%real2(info, p%corner_normal)
      case (f_corner_offset); call visitor%real2(info, p%corner_offset)
      case (f_wall_friction); call visitor%real1(info, p%wall_friction)
      case (f_wall_open_time); call visitor%real1(info, p%wall_open_time)
      case (f_wall_reverse_time); call visitor%real1(info, p%wall_reverse_time)
      case (f_wall_start_time); call visitor%real1(info, p%wall_start_time)
      case (f_wall_start_velocity); call visitor%real2(info, p%wall_start_velocity)
      case (f_wall_stop_time); call visitor%real1(info, p%wall_stop_time)
      case (f_contact_force); call visitor%real1(info, p%contact_force)
      case (f_contact_normal); call visitor%real2(info, p%contact_normal)
      case (f_contact_friction); call visitor%real1(info, p%contact_friction)
      case (f_contact_velocity); call visitor%real2(info, p%contact_velocity)
      case default
        ! derived fields (wall_force, von_mises) have no array
      end select
    end associate
  end subroutine visit_field

  !> Visit every stored field; with `present_only`, only those particle set `p` has.
  subroutine visit_fields(p, visitor, present_only, selected)
    type(particles_t), intent(inout) :: p
    class(field_visitor_t), intent(inout) :: visitor
    logical, intent(in) :: present_only
    logical, intent(in), optional :: selected(:)   !< per table entry: visit it (default all)
    integer :: k

    do k = 1, size(table)
      if (table(k)%derived) cycle
      if (present_only .and. .not. field_present(p, table(k))) cycle
      if (present(selected)) then
        if (.not. selected(k)) cycle
      end if
      call visit_field(p, k, visitor)
    end do
  end subroutine visit_fields

  !> The table entries named in `names` (a selection for pack_particles and unpack_particles).
  function field_selection(names) result(selected)
    character(len=*), intent(in) :: names(:)
    logical :: selected(size(table))
    integer :: k

    do k = 1, size(table)
      selected(k) = any(names == table(k)%name)
    end do
  end function field_selection

  !> The particle arrays of n particles: every field allocated, those the set does not have with
  !> zero particles (so they can be passed and looped over without a test). The flags are the
  !> particle set's traits; the arrays follow from them.
  subroutine allocate_particles(p, n, dim, strength, artificial_stress, n_history, walls, volumetric, corrected)
    type(particles_t), intent(out) :: p
    integer, intent(in) :: n, dim, n_history
    logical, intent(in) :: strength, artificial_stress
    logical, intent(in), optional :: walls, volumetric, corrected
    type(allocator_t) :: allocator
    integer :: group

    p%n = n
    p%dim = dim
    p%strength = strength
    p%artificial_stress = strength .and. artificial_stress
    p%corrected = .false.
    if (present(corrected)) p%corrected = strength .and. corrected
    p%volumetric = .false.
    if (present(volumetric)) p%volumetric = volumetric
    p%has_walls = .false.
    if (present(walls)) p%has_walls = walls
    allocator%n = n
    allocator%dim = dim
    allocator%n_history = n_history
    allocator%has = [(group_present(p, group), group = 1, size(allocator%has))]
    call visit_fields(p, allocator, present_only=.false.)
  end subroutine allocate_particles

  !> n particles with the same traits and field shapes as `template` (fields at their initial
  !> values): the set a migration or a gather fills.
  subroutine allocate_like(p, template, n)
    type(particles_t), intent(out) :: p
    type(particles_t), intent(in) :: template
    integer, intent(in) :: n

    call allocate_particles(p, n, template%dim, strength=template%strength, &
      artificial_stress=template%artificial_stress, n_history=size(template%history, 1), &
      walls=template%has_walls, volumetric=template%volumetric, corrected=template%corrected)
    p%axisymmetric = template%axisymmetric
  end subroutine allocate_like

  !> Values one particle has over all the fields its set stores (the packed size of a particle;
  !> from the fields' shapes, so an empty set has the same width as a full one).
  integer function particle_width(p, selected) result(width)
    type(particles_t), intent(inout) :: p
    logical, intent(in), optional :: selected(:)
    type(width_counter_t) :: counter

    call visit_fields(p, counter, present_only=.true., selected=selected)
    width = counter%width
  end function particle_width

  !> Every stored field (or the `selected` ones) of particles `list`, packed into `buffer`
  !> (particle_width values each).
  subroutine pack_particles(p, list, buffer, selected)
    type(particles_t), intent(inout) :: p
    integer, intent(in) :: list(:)
    real(dp), allocatable, intent(out) :: buffer(:)
    logical, intent(in), optional :: selected(:)
    type(packer_t) :: packer

    packer%list = list
    allocate (packer%buffer(particle_width(p, selected) * size(list)))
    call visit_fields(p, packer, present_only=.true., selected=selected)
    call move_alloc(packer%buffer, buffer)
  end subroutine pack_particles

  !> The values `buffer` (from pack_particles of `count` particles) into places first.. of `p`,
  !> or into places `list` (first is then ignored).
  subroutine unpack_particles(p, first, count, buffer, list, selected)
    type(particles_t), intent(inout) :: p
    integer, intent(in) :: first, count
    real(dp), intent(in) :: buffer(:)
    integer, intent(in), optional :: list(:)
    logical, intent(in), optional :: selected(:)
    type(unpacker_t) :: unpacker

    if (count == 0) return
    unpacker%first = first
    unpacker%count = count
    if (present(list)) unpacker%list = list
    unpacker%buffer = buffer
    call visit_fields(p, unpacker, present_only=.true., selected=selected)
  end subroutine unpack_particles

  !> Put old particle order(k) in place k, for every field (neighbours close in memory after a
  !> position-code sort); `order` may be shorter than n (removal). Ids travel with their
  !> particles, so output stays in id order.
  subroutine reorder_particles(p, order)
    type(particles_t), intent(inout) :: p
    integer, intent(in) :: order(:)
    type(reorderer_t) :: reorderer

    reorderer%order = order
    call visit_fields(p, reorderer, present_only=.true.)
  end subroutine reorder_particles

  !> Keep only the particles where `keep` is true (in their present order): particles that left
  !> the domain, or the wall particles of an opening that has opened, are removed.
  subroutine keep_particles(p, keep)
    type(particles_t), intent(inout) :: p
    logical, intent(in) :: keep(:)
    integer, allocatable :: order(:)
    integer :: k

    order = pack([(k, k = 1, p%n)], keep)
    call reorder_particles(p, order)
    p%n = size(order)
  end subroutine keep_particles

  !> The component names of field `info` that a `dim`-dimensional set has.
  function field_components(info, dim) result(names)
    type(field_info_t), intent(in) :: info
    integer, intent(in) :: dim
    character(len=16), allocatable :: names(:)
    character(len=16) :: words(9)
    integer :: count, used

    call split_words(info%components, words, count)
    select case (info%rule)
    case (rule_dim)
      used = min(dim, count)
    case (rule_stress)
      used = stress_components(max(1, min(dim, 3)))
    case default
      used = count
    end select
    names = words(1:used)
  end function field_components

  !> Names of the real fields written to each frame of particle set p, in frame order.
  function output_names(p) result(names)
    type(particles_t), intent(in) :: p
    character(len=16), allocatable :: names(:)

    names = listed_names(p, integers=.false., outputs_only=.true.)
  end function output_names

  !> Names of the integer fields written to each frame (id, type, material).
  function integer_output_names(p) result(names)
    type(particles_t), intent(in) :: p
    character(len=16), allocatable :: names(:)

    names = listed_names(p, integers=.true., outputs_only=.true.)
  end function integer_output_names

  !> Every name that can be read from particle set p (frames' fields, the integer fields and
  !> the accelerations), for the API and the unknown-field message.
  function readable_names(p) result(names)
    type(particles_t), intent(in) :: p
    character(len=16), allocatable :: names(:)

    names = [character(len=16) :: listed_names(p, integers=.false., outputs_only=.false.), &
             listed_names(p, integers=.true., outputs_only=.false.)]
  end function readable_names

  function listed_names(p, integers, outputs_only) result(names)
    type(particles_t), intent(in) :: p
    logical, intent(in) :: integers, outputs_only
    character(len=16), allocatable :: names(:)
    integer :: k

    allocate (names(0))
    do k = 1, size(table)
      if (table(k)%is_integer .neqv. integers) cycle
      if (outputs_only .and. .not. table(k)%output) cycle
      if (len_trim(table(k)%components) == 0) cycle
      if (.not. field_present(p, table(k))) cycle
      names = [character(len=16) :: names, field_components(table(k), p%dim)]
    end do
  end function listed_names

  !> Which table entry and component a readable name is (field 0 when it is none of set p's).
  subroutine find_component(p, name, field, component)
    type(particles_t), intent(in) :: p
    character(len=*), intent(in) :: name
    integer, intent(out) :: field, component
    character(len=16), allocatable :: names(:)
    integer :: k, j

    field = 0
    component = 0
    do k = 1, size(table)
      if (len_trim(table(k)%components) == 0) cycle
      if (.not. field_present(p, table(k))) cycle
      names = field_components(table(k), p%dim)
      do j = 1, size(names)
        if (names(j) == name) then
          field = k
          component = j
          return
        end if
      end do
    end do
  end subroutine find_component

  !> Blank-separated words of `text` into `words` (at most size(words)).
  pure subroutine split_words(text, words, count)
    character(len=*), intent(in) :: text
    character(len=*), intent(out) :: words(:)
    integer, intent(out) :: count
    integer :: start, finish

    count = 0
    words = ''
    start = 1
    do while (count < size(words))
      do while (start <= len(text))
        if (text(start:start) /= ' ') exit
        start = start + 1
      end do
      if (start > len(text)) exit
      finish = index(text(start:), ' ')
      if (finish == 0) then
        finish = len(text)
      else
        finish = start + finish - 2
      end if
      count = count + 1
      words(count) = text(start:finish)
      start = finish + 1
    end do
  end subroutine split_words

  ! ---- allocation

  !> Extents of a field's leading dimensions and its particle count in set `self`.
  pure function extents(self, info) result(shape_)
    class(allocator_t), intent(in) :: self
    type(field_info_t), intent(in) :: info
    integer :: shape_(3)
    integer :: j

    do j = 1, 2
      select case (info%lead(j))
      case (shape_dim)
        shape_(j) = self%dim
      case (shape_history)
        shape_(j) = self%n_history
      case default
        shape_(j) = info%lead(j)
      end select
    end do
    shape_(3) = 0
    if (self%has(info%group)) shape_(3) = self%n
  end function extents

  !> The value a field starts from: times of walls that never open, reverse, start or stop are
  !> never reached; the ring moment is 1 (planar sums); particles are real and of material 1.
  pure real(dp) function initial_value(info) result(value)
    type(field_info_t), intent(in) :: info

    select case (info%name)
    case ('wall_open_time', 'wall_reverse_time', 'wall_start_time', 'wall_stop_time')
      value = huge(1.0_dp)
    case ('hoop_factor')
      value = 1.0_dp
    case default
      value = 0.0_dp
    end select
  end function initial_value

  subroutine allocate_real1(self, info, a)
    class(allocator_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:)
    integer :: s(3)

    s = extents(self, info)
    allocate (a(s(3)))
    a = initial_value(info)
  end subroutine allocate_real1

  subroutine allocate_real2(self, info, a)
    class(allocator_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :)
    integer :: s(3)

    s = extents(self, info)
    allocate (a(s(1), s(3)))
    a = initial_value(info)
  end subroutine allocate_real2

  subroutine allocate_real3(self, info, a)
    class(allocator_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :, :)
    integer :: s(3)

    s = extents(self, info)
    allocate (a(s(1), s(2), s(3)))
    a = initial_value(info)
  end subroutine allocate_real3

  subroutine allocate_int1(self, info, a)
    class(allocator_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    integer, allocatable, intent(inout) :: a(:)
    integer :: s(3)

    s = extents(self, info)
    allocate (a(s(3)))
    select case (info%name)
    case ('ptype')
      a = type_real
    case ('material')
      a = 1
    case default
      a = 0
    end select
  end subroutine allocate_int1

  ! ---- reordering

  subroutine reorder_real1(self, info, a)
    class(reorderer_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:)
    if (size(a) > 0) a = a(self%order)
  end subroutine reorder_real1

  subroutine reorder_real2(self, info, a)
    class(reorderer_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :)
    if (size(a, 2) > 0) a = a(:, self%order)
  end subroutine reorder_real2

  subroutine reorder_real3(self, info, a)
    class(reorderer_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :, :)
    if (size(a, 3) > 0) a = a(:, :, self%order)
  end subroutine reorder_real3

  subroutine reorder_int1(self, info, a)
    class(reorderer_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    integer, allocatable, intent(inout) :: a(:)
    if (size(a) > 0) a = a(self%order)
  end subroutine reorder_int1

  ! ---- packing (a field with no particles in this set takes no room)

  subroutine pack_real1(self, info, a)
    class(packer_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:)
    integer :: k
    if (size(a) == 0) return
    do k = 1, size(self%list)
      self%buffer(self%used + k) = a(self%list(k))
    end do
    self%used = self%used + size(self%list)
  end subroutine pack_real1

  subroutine pack_real2(self, info, a)
    class(packer_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :)
    integer :: k, m
    if (size(a, 2) == 0) return
    m = size(a, 1)
    do k = 1, size(self%list)
      self%buffer(self%used + 1:self%used + m) = a(:, self%list(k))
      self%used = self%used + m
    end do
  end subroutine pack_real2

  subroutine pack_real3(self, info, a)
    class(packer_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :, :)
    integer :: k, m
    if (size(a, 3) == 0) return
    m = size(a, 1) * size(a, 2)
    do k = 1, size(self%list)
      self%buffer(self%used + 1:self%used + m) = reshape(a(:, :, self%list(k)), [m])
      self%used = self%used + m
    end do
  end subroutine pack_real3

  subroutine pack_int1(self, info, a)
    class(packer_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    integer, allocatable, intent(inout) :: a(:)
    integer :: k
    if (size(a) == 0) return
    do k = 1, size(self%list)
      self%buffer(self%used + k) = real(a(self%list(k)), dp)
    end do
    self%used = self%used + size(self%list)
  end subroutine pack_int1

  subroutine unpack_real1(self, info, a)
    class(unpacker_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:)
    if (size(a) == 0) return
    if (allocated(self%list)) then
      a(self%list) = self%buffer(self%used + 1:self%used + self%count)
    else
      a(self%first:self%first + self%count - 1) = self%buffer(self%used + 1:self%used + self%count)
    end if
    self%used = self%used + self%count
  end subroutine unpack_real1

  subroutine unpack_real2(self, info, a)
    class(unpacker_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :)
    integer :: m
    if (size(a, 2) == 0) return
    m = size(a, 1)
    if (allocated(self%list)) then
      a(:, self%list) = reshape(self%buffer(self%used + 1:self%used + m * self%count), [m, self%count])
    else
      a(:, self%first:self%first + self%count - 1) = reshape(self%buffer(self%used + 1:self%used + m * self%count), &
        [m, self%count])
    end if
    self%used = self%used + m * self%count
  end subroutine unpack_real2

  subroutine unpack_real3(self, info, a)
    class(unpacker_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :, :)
    integer :: m
    if (size(a, 3) == 0) return
    m = size(a, 1) * size(a, 2)
    if (allocated(self%list)) then
      a(:, :, self%list) = reshape(self%buffer(self%used + 1:self%used + m * self%count), &
        [size(a, 1), size(a, 2), self%count])
    else
      a(:, :, self%first:self%first + self%count - 1) = reshape(self%buffer(self%used + 1:self%used + m * self%count), &
        [size(a, 1), size(a, 2), self%count])
    end if
    self%used = self%used + m * self%count
  end subroutine unpack_real3

  subroutine unpack_int1(self, info, a)
    class(unpacker_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    integer, allocatable, intent(inout) :: a(:)
    if (size(a) == 0) return
    if (allocated(self%list)) then
      a(self%list) = nint(self%buffer(self%used + 1:self%used + self%count))
    else
      a(self%first:self%first + self%count - 1) = nint(self%buffer(self%used + 1:self%used + self%count))
    end if
    self%used = self%used + self%count
  end subroutine unpack_int1

  subroutine width_real1(self, info, a)
    class(width_counter_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:)
    self%width = self%width + 1
  end subroutine width_real1

  subroutine width_real2(self, info, a)
    class(width_counter_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :)
    self%width = self%width + size(a, 1)
  end subroutine width_real2

  subroutine width_real3(self, info, a)
    class(width_counter_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :, :)
    self%width = self%width + size(a, 1) * size(a, 2)
  end subroutine width_real3

  subroutine width_int1(self, info, a)
    class(width_counter_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    integer, allocatable, intent(inout) :: a(:)
    self%width = self%width + 1
  end subroutine width_int1

  ! ---- the defaults of field_visitor_t: nothing

  subroutine ignore_real1(self, info, a)
    class(field_visitor_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:)
  end subroutine ignore_real1

  subroutine ignore_real2(self, info, a)
    class(field_visitor_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :)
  end subroutine ignore_real2

  subroutine ignore_real3(self, info, a)
    class(field_visitor_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :, :)
  end subroutine ignore_real3

  subroutine ignore_int1(self, info, a)
    class(field_visitor_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    integer, allocatable, intent(inout) :: a(:)
  end subroutine ignore_int1

end module particle_fields
