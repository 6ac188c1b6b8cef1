!> Walls of virtual particles. The thesis (Paper A) describes its walls by "virtual nodes" with no
!> velocity of their own and masses and densities like the real nodes; here they may also move at
!> a prescribed velocity (the die-filling shoe) and be removed at a given time (an outlet).
!>
!> State of a wall particle w, extrapolated from the material particles f beside it (the
!> generalised wall boundary of Adami, Hu & Adams 2012, J. Comput. Phys. 231:7057, Eq. 27, applied
!> to pressure and deviatoric stress), with the Shepard weights W_wf:
!>   p_w = (sum_f p_f W_wf + (g - a_w) . sum_f rho_f (x_w - x_f) W_wf) / sum_f W_wf
!>   s_w = sum_f s_f W_wf / sum_f W_wf,   rho_w, c_w likewise.
!> The hydrostatic term keeps a column under gravity at rest against the wall. In the pair sums
!> (forces) the bracket of a wall pair loses its shear part on the wall plane, so the wall carries
!> no shear traction (free slip), while the normal stresses along the wall complete the kernel
!> support of their gradients (a vertical wall still helps carry a column's weight).
!>
!> Each pair of a material particle i with a wall particle j sees the wall move only along its
!> normal n_j: relative velocities enter the velocity gradient, continuity and viscosity through
!> their normal part. So a wall without friction is free-slip.
!> Friction is Coulomb's law applied per particle when the time step is known (`apply_wall_friction`):
!> the tangential velocity relative to the wall after the kick is removed (stick) when that needs
!> no more than mu N per unit mass, else reduced by mu N (slip), N being the normal force per unit
!> mass the walls push the particle with. This is the return mapping of a rigid-plastic contact.
!>
!> A convex corner block (`corner_normal`: the die's top edges) is the wedge between two faces
!> meeting at its vertex; a material particle sees it from the wedge's nearest point
!> (wall_pair_normal): beside one face, that face's normal; beyond both, the direction from the
!> edge. With one diagonal normal for the whole block, powder sliding over the table past the
!> die's edge moved away from the block along that normal, which the pairs read as expansion:
!> the continuity density of the shoe's bottom row fell from 3150 to 400 kg/m3 in 0.02 s.
module wall_particles
  use kinds, only: dp
  use parallel_config, only: parallel_light, parallel_pairs
  use pair_list, only: pair_list_t
  use particles, only: particles_t, type_virtual, type_real, true_density
  implicit none
  private
  public :: update_wall_state, apply_wall_friction, add_contact, finish_contacts, keep_out_of_walls
  public :: wall_pair_normal

contains

  !> The normal along which wall particle w acts on material particle i: the wall's normal, or
  !> for a convex corner block (faces n1 = wall_normal, n2 = corner_normal, vertex x_c), with
  !> a_k = (x_i - x_c) . n_k: (a1 n1 + a2 n2) / |a1 n1 + a2 n2| where a1, a2 > 0 (beyond both
  !> faces: from the edge), else the normal of the face with the larger a_k (beside that face).
  pure function wall_pair_normal(p, i, w) result(n)
    type(particles_t), intent(in) :: p
    integer, intent(in) :: i, w
    real(dp) :: n(3)
    real(dp) :: d(3), a1, a2, length
    integer :: dim

    dim = p%dim
    n = 0.0_dp
    n(1:dim) = p%wall_normal(1:dim, w)
    if (all(p%corner_normal(1:dim, w) == 0.0_dp)) return
    d = 0.0_dp
    d(1:dim) = p%x(1:dim, i) - p%x(1:dim, w) - p%corner_offset(1:dim, w)
    a1 = dot_product(d(1:dim), p%wall_normal(1:dim, w))
    a2 = dot_product(d(1:dim), p%corner_normal(1:dim, w))
    if (a1 > 0.0_dp .and. a2 > 0.0_dp) then
      n(1:dim) = a1 * p%wall_normal(1:dim, w) + a2 * p%corner_normal(1:dim, w)
      length = sqrt(sum(n(1:dim)**2))
      n(1:dim) = n(1:dim) / length
    else if (a2 > a1) then
      n(1:dim) = p%corner_normal(1:dim, w)
    end if
  end function wall_pair_normal

  !> Extrapolate density, pressure, deviatoric stress and sound speed to every wall particle
  !> from its material neighbours, and zero its rates (wall particles follow their prescription).
  subroutine update_wall_state(pairs, gravity, p)
    type(pair_list_t), intent(in) :: pairs
    real(dp), intent(in) :: gravity(3)
    type(particles_t), intent(inout) :: p
    integer :: w, f, k, dim
    real(dp) :: weight, total, rho_sum, p_sum, c_sum, s_sum(6), hydrostatic

    if (.not. p%has_walls) return
    dim = p%dim
    !$omp parallel do default(none) shared(pairs, gravity, p, dim) &
    !$omp private(w, f, k, weight, total, rho_sum, p_sum, c_sum, s_sum, hydrostatic) &
    !$omp schedule(static) if(p%n >= parallel_pairs)
    do w = 1, p%n
      if (p%ptype(w) /= type_virtual) cycle
      total = 0.0_dp
      rho_sum = 0.0_dp
      p_sum = 0.0_dp
      c_sum = 0.0_dp
      s_sum = 0.0_dp
      hydrostatic = 0.0_dp
      do k = pairs%start(w), pairs%start(w + 1) - 1
        f = pairs%neighbour(k)
        if (p%ptype(f) == type_virtual) cycle
        weight = pairs%w(k)
        total = total + weight
        rho_sum = rho_sum + true_density(p, f) * weight
        p_sum = p_sum + p%p(f) * weight
        c_sum = c_sum + p%c(f) * weight
        ! walls move at constant velocity: a_w = 0
        hydrostatic = hydrostatic + true_density(p, f) * weight * &
          dot_product(gravity(1:dim), p%x(1:dim, w) - p%x(1:dim, f))
        if (p%strength) s_sum = s_sum + p%stress(:, f) * weight
      end do
      if (total > 0.0_dp) then
        p%rho(w) = rho_sum / total
        ! a ring of the wall: eta = 2 pi r rho at its own radius
        if (p%axisymmetric) p%rho(w) = 2.0_dp * acos(-1.0_dp) * p%x(1, w) * p%rho(w)
        p%p(w) = (p_sum + hydrostatic) / total
        p%c(w) = c_sum / total
        if (p%strength) p%stress(:, w) = s_sum / total
      else
        p%p(w) = 0.0_dp
        if (p%strength) p%stress(:, w) = 0.0_dp
      end if
      p%a(:, w) = 0.0_dp
      p%de(w) = 0.0_dp
      p%drho(w) = 0.0_dp
      p%rho_half(w) = p%rho(w)
      if (p%strength) then
        p%stress_rate(:, w) = 0.0_dp
        p%stress_half(:, w) = p%stress(:, w)
      end if
    end do
    !$omp end parallel do
  end subroutine update_wall_state

  !> Add the normal pair force per unit mass `push` of wall particle j on particle i to i's
  !> contact sums: the net normal force, and the normal, friction and wall velocity weighted by
  !> the pushing part of each pair.
  pure subroutine add_contact(push, normal, friction, velocity, dim, sums)
    real(dp), intent(in) :: push, normal(:), friction, velocity(:)
    integer, intent(in) :: dim
    real(dp), intent(inout) :: sums(9)   !< net, weight, friction, normal(3), velocity(3)
    real(dp) :: weight

    weight = max(push, 0.0_dp)
    sums(1) = sums(1) + push
    sums(2) = sums(2) + weight
    sums(3) = sums(3) + weight * friction
    sums(4:3 + dim) = sums(4:3 + dim) + weight * normal(1:dim)
    sums(7:6 + dim) = sums(7:6 + dim) + weight * velocity(1:dim)
  end subroutine add_contact

  !> Store particle i's contact from its sums; no contact unless the walls push it on balance.
  pure subroutine finish_contacts(i, dim, sums, p)
    integer, intent(in) :: i, dim
    real(dp), intent(in) :: sums(9)
    type(particles_t), intent(inout) :: p
    real(dp) :: length

    p%contact_force(i) = 0.0_dp
    p%contact_normal(1:dim, i) = 0.0_dp
    p%contact_friction(i) = 0.0_dp
    p%contact_velocity(1:dim, i) = 0.0_dp
    length = sqrt(sum(sums(4:3 + dim)**2))
    if (sums(1) <= 0.0_dp .or. sums(2) <= 0.0_dp .or. length <= 0.0_dp) return
    p%contact_force(i) = sums(1)
    p%contact_normal(1:dim, i) = sums(4:3 + dim) / length
    p%contact_friction(i) = sums(3) / sums(2)
    p%contact_velocity(1:dim, i) = sums(7:6 + dim) / sums(2)
  end subroutine finish_contacts

  !> Coulomb friction on the material particles in contact with a wall, once the step is known:
  !> the kick v_{n+1/2} = v_{n-1/2} + span a_n would leave a tangential velocity v_t relative to
  !> the wall; friction takes it away if |v_t| <= mu N span (stick), else reduces it by mu N span.
  subroutine apply_wall_friction(p, span)
    type(particles_t), intent(inout) :: p
    real(dp), intent(in) :: span
    integer :: i, dim
    real(dp) :: n(3), v_rel(3), v_t(3), speed, capacity

    if (.not. p%has_walls .or. span <= 0.0_dp) return
    dim = p%dim
    !$omp parallel do default(none) shared(p, span, dim) private(i, n, v_rel, v_t, speed, capacity) &
    !$omp schedule(static) if(p%n >= parallel_light)
    do i = 1, p%n
      if (p%ptype(i) /= type_real) cycle
      if (p%contact_force(i) <= 0.0_dp .or. p%contact_friction(i) <= 0.0_dp) cycle
      n(1:dim) = p%contact_normal(1:dim, i)
      v_rel(1:dim) = p%v_half(1:dim, i) + span * p%a(1:dim, i) - p%contact_velocity(1:dim, i)
      v_t(1:dim) = v_rel(1:dim) - dot_product(v_rel(1:dim), n(1:dim)) * n(1:dim)
      speed = sqrt(sum(v_t(1:dim)**2))
      if (speed <= 0.0_dp) cycle
      capacity = p%contact_friction(i) * p%contact_force(i) * span
      p%a(1:dim, i) = p%a(1:dim, i) - min(1.0_dp, capacity / speed) * v_t(1:dim) / span
    end do
    !$omp end parallel do
  end subroutine apply_wall_friction

  !> No material particle may pass a wall's surface. The wall forces act through the stress, so a
  !> particle that carries none (separated powder, a stream under the tension cutoff) would fly
  !> through the wall particles. The surface lies half a spacing out from the first layer along
  !> the wall normal: a particle that has come closer than that to a wall particle whose cell it
  !> faces (tangential offset at most half that particle's spacing) is put back onto the surface
  !> along the normal, and its velocity toward the wall, relative to the wall, is removed (a
  !> perfectly inelastic contact). Particles at rest on a wall sit a whole spacing from the
  !> first layer and are never touched. The deepest penetration found among the particle's wall
  !> neighbours decides; then the search is repeated from the corrected position, up to once
  !> per dimension, for a particle in a concave corner: pushed back onto the floor, it is level
  !> with the edge of the side wall's lowest cell and only then seen to be inside that wall
  !> (with one pass, a particle in a die's floor corner slid 1 mm under the side wall).
  subroutine keep_out_of_walls(pairs, p, moved, counted)
    type(pair_list_t), intent(in) :: pairs
    type(particles_t), intent(inout) :: p
    integer, intent(out) :: moved   !< particles put back in this call
    !> the particles counted in `moved` (all by default; an MPI rank counts its own particles)
    logical, intent(in), optional :: counted(:)
    integer :: i, w, k, dim, worst, pass
    logical :: counts_all
    real(dp) :: offset(3), n(3), depth, deepest, lateral, approach
    ! round-off allowance on the cell's half-width (the lateral offset is a difference of squares):
    ! a particle just put back onto a floor is level with the side wall's cell edge to round-off
    real(dp), parameter :: lateral_slack = 1.0e-9_dp

    moved = 0
    if (.not. p%has_walls) return
    dim = p%dim
    counts_all = .not. present(counted)
    !$omp parallel do default(none) shared(pairs, p, dim, counts_all, counted) private(i, w, k, worst, offset, n, depth, deepest, &
    !$omp lateral, approach, pass) reduction(+:moved) schedule(static) if(p%n >= parallel_light)
    do i = 1, p%n
      if (p%ptype(i) /= type_real) cycle
      do pass = 1, dim
        deepest = 0.0_dp
        worst = 0
        do k = pairs%start(i), pairs%start(i + 1) - 1
          w = pairs%neighbour(k)
          if (p%ptype(w) /= type_virtual) cycle
          offset(1:dim) = p%x(1:dim, i) - p%x(1:dim, w)
          n = wall_pair_normal(p, i, w)
          depth = 0.5_dp * p%spacing(w) - dot_product(offset(1:dim), n(1:dim))
          if (depth <= deepest) cycle
          lateral = sqrt(max(sum(offset(1:dim)**2) - (0.5_dp * p%spacing(w) - depth)**2, 0.0_dp))
          if (lateral > 0.5_dp * p%spacing(w) * (1.0_dp + lateral_slack)) cycle
          deepest = depth
          worst = w
        end do
        if (worst == 0) exit
        if (pass == 1) then
          if (counts_all) then
            moved = moved + 1
          else if (counted(i)) then
            moved = moved + 1
          end if
        end if
        n = wall_pair_normal(p, i, worst)
        p%x(1:dim, i) = p%x(1:dim, i) + deepest * n(1:dim)
        approach = dot_product(p%v(1:dim, i) - p%v(1:dim, worst), n(1:dim))
        if (approach < 0.0_dp) p%v(1:dim, i) = p%v(1:dim, i) - approach * n(1:dim)
        approach = dot_product(p%v_half(1:dim, i) - p%v(1:dim, worst), n(1:dim))
        if (approach < 0.0_dp) p%v_half(1:dim, i) = p%v_half(1:dim, i) - approach * n(1:dim)
      end do
    end do
    !$omp end parallel do
  end subroutine keep_out_of_walls

end module wall_particles
