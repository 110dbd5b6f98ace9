"""The exact contact-line length L(xi) of docs/theory.md §7.2, written independently of
gearjax._excitation: the reference that tests/test_contact.py checks against the Fourier
series of §7.3 and tests/test_excitation.py checks the dynamics' line integrals against.

Float64 (set here, as gearjax does), jit/vmap/grad-friendly. SI units throughout: m, rad,
N/m, and N/m² for stiffness per unit length.

Geometry of the plane of action (the base plane), used by every function here:

* ``s``: transverse coordinate along the line of action, measured from the
  start of the active path of contact. The active zone is ``0 <= s <= A`` with
  ``A = eps_alpha * base_pitch`` (docs/theory.md §12 point 8: the path between the two
  tip circles, not the tangent-to-tangent length).
* ``z``: axial coordinate across the face, ``0 <= z <= b``.
* Contact line ``m`` is the straight segment ``s = s_m - z tan(βb)``,
  ``z in [0, b]``. Its end on the face ``z = 0`` (the "leading end") sits at
  ``s_m = (xi mod pbt) + m pbt``; the other end trails it by
  ``B = b tan βb = eps_beta * pbt``. All lines move with ``xi``.

**Origin of xi**: at ``xi = 0`` (mod pbt) the leading end of a contact line is
exactly at the start of the path of contact (``s = 0``), i.e. a new line is
about to enter the zone. With this origin the exact form and the theory manual's Fourier
series agree pointwise (no extra phase).
"""

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402


def _check_line_count(eps_alpha, eps_beta, max_lines):
    """Raise if ``max_lines`` cannot cover the pattern; skipped for tracers."""
    leaves = (eps_alpha, eps_beta)
    if any(isinstance(v, jax.core.Tracer) for v in leaves):
        return
    total = np.max(np.asarray(eps_alpha, float) + np.asarray(eps_beta, float))
    if not np.isfinite(total) or total > max_lines:
        raise ValueError(
            f"eps_alpha + eps_beta = {total:g} needs max_lines >= {np.ceil(total):g} "
            f"(got max_lines={max_lines})"
        )


def _fraction_in_zone(s, zone, shift):
    """Fraction of the face width over which a contact line lies in the zone.

    A line with leading end at ``s`` covers transverse positions ``s - u`` for
    ``u`` uniform in ``[0, shift]`` (``shift = b tan βb``). The fraction of ``u``
    with ``0 <= s - u <= zone`` is
    ``(clip(s, 0, shift) - clip(s - zone, 0, shift)) / shift``
    = ``r(s) - r(s - zone)`` with the ramp ``r(x) = clip(x / shift, 0, 1)``.
    As ``shift -> 0`` the ramp tends to the step ``x >= 0``, which is used
    exactly for spur gears, so the formula never divides by zero: the spur line
    (perpendicular to the motion) is fully in for ``0 <= s < zone``.
    """
    positive = shift > 0.0
    safe = jnp.where(positive, shift, 1.0)  # keeps the unused branch (and its grad) finite

    def ramp(x):
        return jnp.where(positive, jnp.clip(x / safe, 0.0, 1.0), (x >= 0.0).astype(x.dtype))

    return ramp(s) - ramp(s - zone)


def contact_length(xi, *, eps_alpha, eps_beta, base_pitch, face_width, base_helix_angle,
                   max_lines: int = 16):
    """Total length L(xi) [m] of the contact lines in the plane of action, exact geometry.

    docs/theory.md §7 (the L(t) of kg(t) = k0 L(t), Eq. 27 of Yu, Mechefske & Timusk 2017):
    straight contact lines inclined at βb, spaced ``base_pitch`` apart along the
    line of action, move through the active rectangle (path of contact
    ``eps_alpha * base_pitch``) × (face width ``b``). Each line contributes its
    part inside the rectangle divided by cos βb:

        L(xi) = (b / cos βb) Σ_m [ r(s_m) - r(s_m - εα pbt) ],
        s_m = (xi mod pbt) + m pbt,  r(x) = clip(x / (εβ pbt), 0, 1)

    (r is the unit step for εβ = 0; see ``_fraction_in_zone``). Periodic in xi
    with period pbt, with mean exactly ``b εα / cos βb``. xi = 0 is where a
    line's leading end (face side z = 0) enters the path of contact.

    Arguments:
        xi: mesh position [m], xi = Rb1 Ω1 t (distance travelled along the line
            of action); any shape.
        eps_alpha: transverse contact ratio εα [-].
        eps_beta: overlap ratio εβ = b tan βb / pbt [-], >= 0. It sets the
            transverse shift of a line across the face (εβ pbt); the caller must
            keep it consistent with ``face_width`` and ``base_helix_angle`` (the
            Fourier form takes the same arguments, so both stay comparable).
        base_pitch: transverse base pitch pbt [m].
        face_width: face width b [m].
        base_helix_angle: base helix angle βb [rad] (only its cosine enters here).
        max_lines: static number of lines summed; must be >= eps_alpha + eps_beta
            (checked when the ratios are concrete).

    Returns:
        L [m], broadcast shape of the inputs.
    """
    _check_line_count(eps_alpha, eps_beta, max_lines)
    xi, eps_alpha, eps_beta, base_pitch, face_width, base_helix_angle = jnp.broadcast_arrays(
        *(jnp.asarray(v, dtype=float) for v in
          (xi, eps_alpha, eps_beta, base_pitch, face_width, base_helix_angle)))
    p = base_pitch[..., None]
    zone = (eps_alpha * base_pitch)[..., None]
    shift = (eps_beta * base_pitch)[..., None]
    # Lines with leading end at s0 + m p; m = -1 covers s0 rounding up to p.
    m = jnp.arange(-1, max_lines, dtype=float)
    s = jnp.mod(xi, base_pitch)[..., None] + m * p
    fraction = jnp.sum(_fraction_in_zone(s, zone, shift), axis=-1)
    return face_width * fraction / jnp.cos(base_helix_angle)


def contact_length_fourier(xi, *, eps_alpha, eps_beta, base_pitch, face_width, base_helix_angle,
                           harmonics: int = 256):
    """Contact-line length L(xi) [m] from the Fourier series of docs/theory.md §7.

        L(xi) = L̄ [1 + 2 Σ_{k=1}^{K} sinc(k εα) sinc(k εβ) cos(2πk xi/pbt − πk(εα+εβ))],
        L̄ = b εα / cos βb,  sinc(x) = sin(πx)/(πx).

    This is the Fourier series of ``contact_length`` (same origin of xi: the
    periodised convolution of the zone [0, εα pbt] with a line's transverse
    extent [0, εβ pbt] gives exactly these coefficients and phase), truncated at
    K = ``harmonics``. For spur gears it shows Gibbs overshoot at the jumps.

    Arguments: as ``contact_length`` (xi, eps_alpha, eps_beta [-], base_pitch [m],
    face_width [m], base_helix_angle [rad]); ``harmonics``: static K.

    Returns:
        L [m], broadcast shape of the inputs.
    """
    xi, eps_alpha, eps_beta, base_pitch, face_width, base_helix_angle = jnp.broadcast_arrays(
        *(jnp.asarray(v, dtype=float) for v in
          (xi, eps_alpha, eps_beta, base_pitch, face_width, base_helix_angle)))
    k = jnp.arange(1, harmonics + 1, dtype=float)
    ea, eb = eps_alpha[..., None], eps_beta[..., None]
    phase = 2.0 * jnp.pi * k * (xi / base_pitch)[..., None] - jnp.pi * k * (ea + eb)
    series = jnp.sum(jnp.sinc(k * ea) * jnp.sinc(k * eb) * jnp.cos(phase), axis=-1)
    mean = face_width * eps_alpha / jnp.cos(base_helix_angle)
    return mean * (1.0 + 2.0 * series)


def mesh_stiffness(xi, k0, *, eps_alpha, eps_beta, base_pitch, face_width, base_helix_angle,
                   max_lines: int = 16):
    """Time-varying mesh stiffness kg = k0 L(xi) [N/m] (Eq. 27, docs/theory.md §7).

    Arguments:
        xi: mesh position [m] (origin as in ``contact_length``).
        k0: mesh stiffness per unit contact length [N/m²] (Case 2: 1.2e10).
        eps_alpha, eps_beta, base_pitch, face_width, base_helix_angle, max_lines:
            as ``contact_length``.

    Returns:
        kg [N/m].
    """
    return jnp.asarray(k0, dtype=float) * contact_length(
        xi, eps_alpha=eps_alpha, eps_beta=eps_beta, base_pitch=base_pitch,
        face_width=face_width, base_helix_angle=base_helix_angle, max_lines=max_lines)
