!> Turns the case's generators into particles.
!> - line/rectangle/box fill [x_min, x_max] with a lattice of the given spacing:
!>   n_d = nint((x_max - x_min)/spacing) points per direction at x_min + (k - 1 + offset) spacing.
!> - disc (2D) and cylinder (3D, along z) keep the points of such a lattice around `centre`
!>   whose distance from the axis lies in [inner_radius, radius).
!> - file reads one particle a line: dim position columns, optionally dim velocity columns.
!> Mass = density * spacing^dim, so regions of different spacing and density can carry equal
!> masses (the Liu & Liu shock tube).
module particle_setup
  use kinds, only: dp
  use errors, only: error_t, fatal_error, status_case_error
  use strings, only: to_text
  use case_type, only: case_t, generator_settings_t, correction_none, shape_line, shape_rectangle, shape_box, &
    shape_disc, shape_cylinder, shape_file, shape_segment
  use particles, only: particles_t, type_real, type_fixed, type_virtual
  use particle_fields, only: allocate_particles
  use material_models, only: traits_of, n_history_of, initial_history
  implicit none
  private
  public :: create_particles

  real(dp), parameter :: max_particles = 2.0e8_dp
  real(dp), parameter :: two_pi = 2.0_dp * acos(-1.0_dp)

  !> Positions (and velocities, for file input) produced by one generator.
  type :: generated_t
    real(dp), allocatable :: x(:, :)
    real(dp), allocatable :: v(:, :)   !< allocated only when the generator gives velocities
    real(dp), allocatable :: area(:)   !< axisymmetric: (r, z) area of each ring's cell
    real(dp), allocatable :: volume(:) !< ring layouts: each particle's cell (area in 2D)
  end type generated_t

contains

  subroutine create_particles(case, p, error)
    type(case_t), intent(in) :: case
    type(particles_t), intent(out) :: p
    type(error_t), allocatable, intent(out) :: error
    type(generated_t), allocatable :: made(:)
    integer :: g, dim, total, next, k, count
    real(dp) :: h, mass

    dim = case%run%dimension
    allocate (made(size(case%generators)))
    total = 0
    do g = 1, size(case%generators)
      call generate(case%generators(g), dim, case%run%axisymmetric, made(g), error)
      if (allocated(error)) then
        error%message = case%path // ': &particles group ' // to_text(g) // ': ' // error%message
        return
      end if
      count = size(made(g)%x, 2)
      if (count == 0) then
        call fatal_error(error, status_case_error, case%path // ': &particles group ' // to_text(g) // &
          ' creates no particle (is spacing = ' // to_text(case%generators(g)%spacing) // &
          ' larger than the region?)')
        return
      end if
      total = total + count
    end do

    call allocate_particles(p, total, dim, any(traits_of(case%materials%model)%strength), &
      case%sph%artificial_stress > 0.0_dp .and. any(traits_of(case%materials%model)%strength), &
      n_history_of(case%materials), walls=any(case%generators%wall), &
      volumetric=any(traits_of(case%materials%model)%volumetric), corrected=case%sph%gradient_correction /= correction_none)
    p%axisymmetric = case%run%axisymmetric
    next = 0
    do g = 1, size(case%generators)
      associate (gen => case%generators(g))
        mass = gen%density * gen%spacing**dim
        h = gen%h
        if (h <= 0.0_dp) h = case%sph%h_factor * gen%spacing
        do k = 1, size(made(g)%x, 2)
          next = next + 1
          p%x(1:dim, next) = made(g)%x(1:dim, k)
          p%spacing(next) = gen%spacing
          if (allocated(made(g)%volume)) mass = gen%density * made(g)%volume(k)
          if (case%run%axisymmetric) then
            ! a ring: mass = rho 2 pi r A for its cell of area A; h from the local spacing
            p%spacing(next) = sqrt(made(g)%area(k))
            mass = gen%density * two_pi * p%x(1, next) * made(g)%area(k)
            h = gen%h
            if (h <= 0.0_dp) h = case%sph%h_factor * p%spacing(next)
          end if
          if (allocated(made(g)%v)) then
            p%v(1:dim, next) = made(g)%v(1:dim, k)
          else
            p%v(1:dim, next) = gen%velocity(1:dim)
          end if
          p%mass(next) = mass
          p%rho(next) = gen%density
          if (case%run%axisymmetric) p%rho(next) = two_pi * p%x(1, next) * gen%density
          p%e(next) = gen%energy
          p%h(next) = h
          p%id(next) = next
          p%ptype(next) = merge(type_fixed, type_real, gen%fixed)
          p%material(next) = gen%material_index
          if (gen%fixed) p%v(1:dim, next) = 0.0_dp
          associate (mat => case%materials(gen%material_index))
            ! eps_v = ln(rho/rho0) of the initial state; Krieg starts on its loading curve
            if (traits_of(mat%model)%volumetric) then
              p%volume_strain(next) = log(gen%density / mat%reference_density)
              p%history(1, next) = initial_history(mat, p%volume_strain(next))
            end if
          end associate
          if (gen%wall) then
            p%ptype(next) = type_virtual
            p%wall_normal(1:dim, next) = gen%wall_normal(1:dim)
            if (gen%wall_facing /= 0) p%wall_normal(1:dim, next) = radial_normal(gen, p%x(1:dim, next), dim)
            if (any(gen%corner_normal(1:dim) /= 0.0_dp)) then
              p%corner_normal(1:dim, next) = gen%corner_normal(1:dim)
              p%corner_offset(1:dim, next) = corner_vertex(gen, dim) - p%x(1:dim, next)
            end if
            p%wall_friction(next) = gen%friction
            if (gen%open_time > 0.0_dp) p%wall_open_time(next) = gen%open_time
            if (gen%reverse_time > 0.0_dp) p%wall_reverse_time(next) = gen%reverse_time
            if (gen%stop_time > 0.0_dp) p%wall_stop_time(next) = gen%stop_time
            if (gen%start_time > 0.0_dp) then
              p%wall_start_time(next) = gen%start_time
              p%wall_start_velocity(1:dim, next) = p%v(1:dim, next)
              p%v(1:dim, next) = 0.0_dp
            end if
          end if
        end do
      end associate
    end do
  end subroutine create_particles

  !> The normal of a round wall at x: radial in the plane across the axis (z in 3D; the disc's
  !> centre in 2D), toward the axis (wall_facing = 'axis') or away from it. A particle on the
  !> axis itself has no radial direction and keeps a zero normal (it cannot be part of a wall
  !> shell, whose inner radius is positive when it faces the axis).
  pure function radial_normal(gen, x, dim) result(normal)
    type(generator_settings_t), intent(in) :: gen
    integer, intent(in) :: dim
    real(dp), intent(in) :: x(dim)
    real(dp) :: normal(dim), length

    normal = 0.0_dp
    normal(1:2) = gen%centre(1:2) - x(1:2)
    length = sqrt(sum(normal(1:2)**2))
    if (length <= 0.0_dp) return
    normal = real(gen%wall_facing, dp) * normal / length
  end function radial_normal

  subroutine generate(gen, dim, axisymmetric, made, error)
    type(generator_settings_t), intent(in) :: gen
    integer, intent(in) :: dim
    logical, intent(in) :: axisymmetric
    type(generated_t), intent(out) :: made
    type(error_t), allocatable, intent(out) :: error
    real(dp) :: lower(3), upper(3)

    if (axisymmetric .and. gen%shape == shape_rectangle .and. gen%equal_mass) then
      call equal_mass_columns(gen%x_min, gen%x_max, gen%spacing, made%x, made%area, error)
      return
    end if
    select case (gen%shape)
    case (shape_segment)
      call segment_layers(gen%x_min, gen%x_max, gen%wall_normal, gen%spacing, gen%layers, made%x)
    case (shape_line, shape_rectangle, shape_box)
      call lattice(gen%x_min, gen%x_max, gen%spacing, gen%offset, dim, made%x, error)
    case (shape_disc, shape_cylinder)
      if (gen%rings) then
        call ring_layout(gen, dim, made%x, made%volume)
        return
      end if
      lower = gen%centre - gen%radius
      upper = gen%centre + gen%radius
      if (gen%shape == shape_cylinder) then
        lower(3) = gen%centre(3)
        upper(3) = gen%centre(3) + gen%length
      end if
      call lattice(lower, upper, gen%spacing, gen%offset, dim, made%x, error)
      if (allocated(error)) return
      call keep_annulus(made%x, gen%centre, gen%inner_radius, gen%radius)
    case (shape_file)
      call read_particle_file(gen%file, dim, made, error)
    end select
    if (allocated(error)) return
    if (axisymmetric) then
      if (any(made%x(1, :) < 0.0_dp)) then
        call fatal_error(error, status_case_error, 'axisymmetric: a particle lies at r = x < 0 (r = ' // &
          to_text(minval(made%x(1, :))) // ')')
        return
      end if
      allocate (made%area(size(made%x, 2)))
      made%area = gen%spacing**2
    end if
  end subroutine generate

  !> Rings of (nearly) equal mass filling [r_lo, r_hi] x [z_lo, z_hi] (thesis Paper A: equal
  !> masses, h equal to the local spacing). A ring's mass is rho 2 pi r s^2 for a square cell of
  !> side s, so equal masses need s(r) = s_out sqrt(r_out / r), with s_out = `spacing` in the
  !> outermost column at r_out = r_hi - s_out / 2. Columns are laid from the outside in: each
  !> column's centre c solves c + s(c)/2 = b, its outer boundary b (Newton), and spans [2c - b, b];
  !> the innermost column takes what is left down to r_lo (at the axis s(r) would grow without
  !> bound). Each column holds nint(height / s(c)) rings; the cell areas are exact, so the total
  !> mass is that of the region.
  subroutine equal_mass_columns(lower, upper, spacing, x, area, error)
    real(dp), intent(in) :: lower(3), upper(3), spacing
    real(dp), allocatable, intent(out) :: x(:, :), area(:)
    type(error_t), allocatable, intent(out) :: error
    real(dp), allocatable :: centres(:), widths(:)
    real(dp) :: r_out, b, c, width, height, dz, f, slope
    integer :: n_columns, column, n_z, k, next, iteration, total
    logical :: last

    height = upper(2) - lower(2)
    r_out = upper(1) - 0.5_dp * spacing
    allocate (centres(0), widths(0))
    b = upper(1)
    do
      ! c + s(c)/2 = b, s(c) = spacing sqrt(r_out / c); f has its minimum at c_min
      last = .false.
      c = b - 0.5_dp * s_of(b)
      do iteration = 1, 50
        if (c <= 0.0_dp) exit
        f = c + 0.5_dp * s_of(c) - b
        slope = 1.0_dp - 0.25_dp * s_of(c) / c
        if (slope <= 0.05_dp) exit
        c = c - f / slope
        if (abs(f) < 1.0e-12_dp * b) exit
      end do
      width = 2.0_dp * (b - c)
      if (c <= lower(1) .or. slope <= 0.05_dp .or. b - width < lower(1) + 0.5_dp * width) then
        last = .true.
        width = b - lower(1)
        c = 0.5_dp * (b + lower(1))
      end if
      centres = [centres, c]
      widths = [widths, width]
      if (size(centres) > 100000) then
        call fatal_error(error, status_case_error, 'equal-mass rings: more than 100000 columns; check spacing')
        return
      end if
      b = b - width
      if (last .or. b <= lower(1)) exit
    end do
    n_columns = size(centres)
    total = 0
    do column = 1, n_columns
      total = total + max(1, nint(height / s_of(centres(column))))
    end do
    allocate (x(2, total), area(total))
    next = 0
    do column = n_columns, 1, -1
      n_z = max(1, nint(height / s_of(centres(column))))
      dz = height / real(n_z, dp)
      do k = 1, n_z
        next = next + 1
        x(:, next) = [centres(column), lower(2) + (real(k, dp) - 0.5_dp) * dz]
        area(next) = widths(column) * dz
      end do
    end do

  contains

    pure real(dp) function s_of(r)
      real(dp), intent(in) :: r
      s_of = spacing * sqrt(r_out / max(r, 1.0e-12_dp * r_out))
    end function s_of
  end subroutine equal_mass_columns

  subroutine lattice(lower, upper, spacing, offset, dim, x, error)
    real(dp), intent(in) :: lower(3), upper(3), spacing, offset
    integer, intent(in) :: dim
    real(dp), allocatable, intent(out) :: x(:, :)
    type(error_t), allocatable, intent(out) :: error
    integer :: counts(3), i, j, k, next, idx(3)
    real(dp) :: estimate

    counts = 1
    estimate = product((upper(1:dim) - lower(1:dim)) / spacing)
    if (estimate > max_particles) then
      allocate (x(dim, 0))
      call fatal_error(error, status_case_error, 'the lattice would hold ' // to_text(estimate) // &
        ' particles; the limit is ' // to_text(max_particles) // ' (check spacing against the region)')
      return
    end if
    counts(1:dim) = nint((upper(1:dim) - lower(1:dim)) / spacing)
    allocate (x(dim, product(counts(1:dim))))
    next = 0
    do k = 1, counts(3)
      do j = 1, counts(2)
        do i = 1, counts(1)
          next = next + 1
          idx = [i, j, k]
          x(1:dim, next) = lower(1:dim) + (real(idx(1:dim) - 1, dp) + offset) * spacing
        end do
      end do
    end do
  end subroutine lattice

  !> A disc or cylinder as concentric rings: nint((radius - inner_radius) / spacing) rings of
  !> equal width dr, ring k at radius r_k = inner_radius + (k - 1/2) dr holding nint(2 pi r_k /
  !> spacing) particles (at least one) equally spaced in angle, every other ring turned by half a
  !> step; in 3D nint(length / spacing) such layers of equal height dz. Each particle's cell is
  !> its share of the ring's annulus, 2 pi r_k dr / n_k (times dz), so the masses add up to the
  !> region's mass exactly and the outer ring lies dr/2 inside the radius: a wall of rings from
  !> that radius outward continues the spacing without a step.
  subroutine ring_layout(gen, dim, x, volume)
    type(generator_settings_t), intent(in) :: gen
    integer, intent(in) :: dim
    real(dp), allocatable, intent(out) :: x(:, :), volume(:)
    integer :: n_rings, n_levels, k, j, m, n_k, next, total
    real(dp) :: dr, dz, r_k, angle

    n_rings = max(1, nint((gen%radius - gen%inner_radius) / gen%spacing))
    dr = (gen%radius - gen%inner_radius) / real(n_rings, dp)
    n_levels = 1
    dz = 1.0_dp
    if (dim == 3) then
      n_levels = max(1, nint(gen%length / gen%spacing))
      dz = gen%length / real(n_levels, dp)
    end if
    total = 0
    do k = 1, n_rings
      r_k = gen%inner_radius + (real(k, dp) - 0.5_dp) * dr
      total = total + max(1, nint(two_pi * r_k / gen%spacing))
    end do
    allocate (x(dim, total * n_levels), volume(total * n_levels))
    next = 0
    do m = 1, n_levels
      do k = 1, n_rings
        r_k = gen%inner_radius + (real(k, dp) - 0.5_dp) * dr
        n_k = max(1, nint(two_pi * r_k / gen%spacing))
        do j = 1, n_k
          next = next + 1
          angle = two_pi * (real(j - 1, dp) + 0.5_dp * real(mod(k, 2), dp)) / real(n_k, dp)
          x(1, next) = gen%centre(1) + r_k * cos(angle)
          x(2, next) = gen%centre(2) + r_k * sin(angle)
          if (dim == 3) x(3, next) = gen%centre(3) + (real(m, dp) - 0.5_dp) * dz
          volume(next) = two_pi * r_k * dr / real(n_k, dp)
          if (dim == 3) volume(next) = volume(next) * dz
        end do
      end do
    end do
  end subroutine ring_layout

  !> Wall particles along the segment a..b (2D): nint(|b - a| / spacing) per layer at the centres
  !> of equal intervals, layer l at (l - 1/2) spacing behind the segment (against the normal), so
  !> the segment is the wall surface as for a rectangle of wall particles.
  subroutine segment_layers(a, b, normal, spacing, layers, x)
    real(dp), intent(in) :: a(3), b(3), normal(3), spacing
    integer, intent(in) :: layers
    real(dp), allocatable, intent(out) :: x(:, :)
    real(dp) :: length, step(2)
    integer :: n, k, l, next

    length = sqrt(sum((b(1:2) - a(1:2))**2))
    n = max(1, nint(length / spacing))
    step = (b(1:2) - a(1:2)) / real(n, dp)
    allocate (x(2, n * layers))
    next = 0
    do l = 1, layers
      do k = 1, n
        next = next + 1
        x(:, next) = a(1:2) + (real(k, dp) - 0.5_dp) * step - (real(l, dp) - 0.5_dp) * spacing * normal(1:2)
      end do
    end do
  end subroutine segment_layers

  !> Keep the points whose distance from the z axis through `centre` is in [inner, outer).
  subroutine keep_annulus(x, centre, inner, outer)
    real(dp), allocatable, intent(inout) :: x(:, :)
    real(dp), intent(in) :: centre(3), inner, outer
    logical, allocatable :: keep(:)
    real(dp) :: r
    integer :: k

    allocate (keep(size(x, 2)))
    do k = 1, size(x, 2)
      r = sqrt((x(1, k) - centre(1))**2 + (x(2, k) - centre(2))**2)
      keep(k) = r >= inner .and. r < outer
    end do
    x = x(:, pack([(k, k = 1, size(x, 2))], keep))
  end subroutine keep_annulus

  !> Text file: per line dim positions, optionally followed by dim velocities; '#' comments.
  subroutine read_particle_file(path, dim, made, error)
    character(len=*), intent(in) :: path
    integer, intent(in) :: dim
    type(generated_t), intent(out) :: made
    type(error_t), allocatable, intent(out) :: error
    integer :: unit, iostat, line_number, n, columns, count, k
    character(len=1024) :: line
    real(dp) :: values(6)
    real(dp), allocatable :: rows(:, :)

    allocate (made%x(dim, 0))
    open (newunit=unit, file=path, status='old', action='read', iostat=iostat)
    if (iostat /= 0) then
      call fatal_error(error, status_case_error, "particle file '" // path // "' cannot be opened")
      return
    end if
    allocate (rows(2 * dim, 1024))
    count = 0
    columns = 0
    line_number = 0
    do
      read (unit, '(a)', iostat=iostat) line
      if (iostat /= 0) exit
      line_number = line_number + 1
      k = index(line, '#')
      if (k > 0) line(k:) = ' '
      if (len_trim(line) == 0) cycle
      n = count_columns(line)
      if (columns == 0) columns = n
      if ((n /= dim .and. n /= 2 * dim) .or. n /= columns) then
        call fatal_error(error, status_case_error, path // ':' // to_text(line_number) // ': expected ' // &
          to_text(dim) // ' position columns, optionally followed by ' // to_text(dim) // &
          ' velocity columns, in every line; found ' // to_text(n))
        close (unit)
        return
      end if
      read (line, *, iostat=iostat) values(1:n)
      if (iostat /= 0) then
        call fatal_error(error, status_case_error, path // ':' // to_text(line_number) // ': not a number in "' // &
          trim(line) // '"')
        close (unit)
        return
      end if
      count = count + 1
      if (count > size(rows, 2)) rows = reshape(rows, [2 * dim, 2 * size(rows, 2)], pad=[0.0_dp])
      rows(1:n, count) = values(1:n)
    end do
    close (unit)
    made%x = rows(1:dim, 1:count)
    if (columns == 2 * dim) made%v = rows(dim + 1:2 * dim, 1:count)
  end subroutine read_particle_file

  integer function count_columns(line) result(n)
    character(len=*), intent(in) :: line
    integer :: k
    logical :: in_word

    n = 0
    in_word = .false.
    do k = 1, len_trim(line)
      if (line(k:k) == ' ' .or. line(k:k) == ',' .or. line(k:k) == achar(9)) then
        in_word = .false.
      else if (.not. in_word) then
        in_word = .true.
        n = n + 1
      end if
    end do
  end function count_columns

  !> The vertex of a corner block (rectangle or box) between its two faces: in each direction the
  !> block's end toward which the two face normals point together (either end along an edge).
  pure function corner_vertex(gen, dim) result(vertex)
    type(generator_settings_t), intent(in) :: gen
    integer, intent(in) :: dim
    real(dp) :: vertex(dim)
    integer :: d
    real(dp) :: toward

    do d = 1, dim
      toward = gen%wall_normal(d) + gen%corner_normal(d)
      if (toward > 0.0_dp) then
        vertex(d) = gen%x_max(d)
      else if (toward < 0.0_dp) then
        vertex(d) = gen%x_min(d)
      else
        vertex(d) = 0.5_dp * (gen%x_min(d) + gen%x_max(d))
      end if
    end do
  end function corner_vertex

end module particle_setup
