// SPDX-License-Identifier: GPL-2.0-or-later
// fix ID group fiberdesign/fluid every N
//
// The fluid's one-way forces on the spheres, computed inside LAMMPS on each rank's own atoms, every N steps:
//   drag      F_d = b (u - v), b = 3 pi mu d f(Re_p), Re_p = rho_f |u - v| d / mu, f Schiller-Naumann
//   pressure  F_p = -V grad p
//   weight    F_g = (rho_p - rho_f) V g
//   rotation  T   = 8 pi mu a^3 (Omega / 2 - omega)
//   zone pull F_i = g_d d_i (xbar - x_i) for the spheres inside the flocculation zone, when one is handed over,
//             xbar their mean over every rank (MPI_Allreduce), none with fewer than two inside
// (the laws of fiberdesign.drag and fiberdesign.forces, whose Python/numba kernels are the reference the tests
// compare with). u, grad p and Omega are sampled bilinearly on the flow's body-fitted (z, xi) node grid, the
// tables fiberdesign.flowfield.sampling reads, after moving points past the outlet onto it (the outlet jet).
// The force is held between calls and applied at every step; the torque acts on call steps, times N (the same
// angular impulse), as the fix-external hook it replaces. Python hands the field and the terms over through
// the C functions at the end of this file (fiberdesign.plugin), once per solve.

#include "atom.h"
#include "error.h"
#include "fix.h"
#include "memory.h"
#include "modify.h"
#include "update.h"
#include "utils.h"
#include "lammps.h"

#include <mpi.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

using namespace LAMMPS_NS;
using namespace FixConst;

extern "C" {

// the interval lookup of one axis (fiberdesign.flowfield.sampling.lookup_table), by name
struct fiberdesign_axis {
  double lo, scale;
  const int64_t *table;
  int64_t table_size;
  const double *upper, *left, *inverse_width;
  int64_t last;
};

// a tabulated field (FieldTables) behind the outlet jet
struct fiberdesign_field {
  const double *nodes;  // (nz + 2, nr + 2, 5): u_r, u_z, dp/dr, dp/dz, omega_theta
  int64_t nz_nodes, nr_nodes;
  fiberdesign_axis z_axis, xi_axis;
  const double *wall, *dwall;  // (nz + 2,)
  double z_first, z_last, outlet_x, outlet_radius;
};

// the flocculation zone's pull (fiberdesign.forces.ZonePull)
struct fiberdesign_zone {
  double centre_x, centre_y, centre_z, radius_squared, gain_per_diameter;
};

// the fluid terms (fiberdesign.forces.FluidTerms)
struct fiberdesign_terms {
  double viscosity, fluid_density;       // Drag
  double pressure_volume;                // PressureGradient (0: the sphere's own volume)
  double buoyant_density, weight_volume; // Weight
  double gravity[3];
  double rotation_viscosity;             // RotationalDrag
};
}

namespace {

struct Axis {
  double lo = 0, scale = 0;
  std::vector<int64_t> table;
  std::vector<double> upper, left, inverse_width;
  int64_t last = 0;

  void locate(double x, int64_t &i, double &t) const
  {
    double b = (x - lo) * scale;
    if (b < 0.0) b = 0.0;
    const double top = (double) (table.size() - 1);
    if (b > top) b = top;
    i = table[(int64_t) b];
    if (x > upper[i] && i < last) i += 1;
    t = (x - left[i]) * inverse_width[i];
    if (t < 0.0) t = 0.0;
    else if (t > 1.0) t = 1.0;
  }
};

double drag_factor(double re)
{
  const double newton = re > 1000.0 ? 1.0 : 0.0;
  return (1.0 + 0.15 * std::pow(re, 0.687)) * (1.0 - newton) + 0.44 * re / 24.0 * newton;
}

}    // namespace

namespace LAMMPS_NS {

class FixFiberdesignFluid : public Fix {
 public:
  FixFiberdesignFluid(LAMMPS *lmp, int narg, char **arg) : Fix(lmp, narg, arg)
  {
    if (narg != 5 || strcmp(arg[3], "every") != 0)
      error->all(FLERR, "Illegal fix fiberdesign/fluid command: fix ID group fiberdesign/fluid every N");
    every = utils::inumeric(FLERR, arg[4], false, lmp);
    if (every < 1) error->all(FLERR, "fix fiberdesign/fluid: every must be >= 1");
    if (!atom->radius_flag || !atom->omega_flag || !atom->torque_flag)
      error->all(FLERR, "fix fiberdesign/fluid needs atoms with radius, omega and torque (atom style sphere)");
    held = nullptr;
    FixFiberdesignFluid::grow_arrays(atom->nmax);
    atom->add_callback(Atom::GROW);
    for (int i = 0; i < atom->nmax; i++) held[i][0] = held[i][1] = held[i][2] = 0.0;
  }

  ~FixFiberdesignFluid() override
  {
    atom->delete_callback(id, Atom::GROW);
    memory->destroy(held);
  }

  int setmask() override { return POST_FORCE; }

  void init() override
  {
    if (!has_field || !has_terms)
      error->all(FLERR, "fix fiberdesign/fluid: no field or terms handed over (fiberdesign.plugin)");
  }

  void setup(int vflag) override { post_force(vflag); }

  void post_force(int) override
  {
    const int nlocal = atom->nlocal;
    int *mask = atom->mask;
    double **f = atom->f;
    if (update->ntimestep % every == 0) compute(nlocal, mask);
    for (int i = 0; i < nlocal; i++)
      if (mask[i] & groupbit) {
        f[i][0] += held[i][0];
        f[i][1] += held[i][1];
        f[i][2] += held[i][2];
      }
  }

  void grow_arrays(int nmax) override { memory->grow(held, nmax, 3, "fiberdesign/fluid:held"); }

  void copy_arrays(int i, int j, int) override
  {
    held[j][0] = held[i][0];
    held[j][1] = held[i][1];
    held[j][2] = held[i][2];
  }

  int pack_exchange(int i, double *buf) override
  {
    buf[0] = held[i][0];
    buf[1] = held[i][1];
    buf[2] = held[i][2];
    return 3;
  }

  int unpack_exchange(int nlocal, double *buf) override
  {
    held[nlocal][0] = buf[0];
    held[nlocal][1] = buf[1];
    held[nlocal][2] = buf[2];
    return 3;
  }

  void set_field(const fiberdesign_field &field)
  {
    const int64_t n = field.nz_nodes * field.nr_nodes * 5;
    nodes.assign(field.nodes, field.nodes + n);
    nz_nodes = field.nz_nodes;
    nr_nodes = field.nr_nodes;
    copy_axis(field.z_axis, z_axis);
    copy_axis(field.xi_axis, xi_axis);
    wall.assign(field.wall, field.wall + nz_nodes);
    dwall.assign(field.dwall, field.dwall + nz_nodes);
    z_first = field.z_first;
    z_last = field.z_last;
    outlet_x = field.outlet_x;
    outlet_radius = field.outlet_radius;
    has_field = true;
  }

  void set_terms(const fiberdesign_terms &t)
  {
    terms = t;
    has_terms = true;
  }

  void set_zone(const fiberdesign_zone *z)
  {
    has_zone = z != nullptr;
    if (z) zone = *z;
  }

  int inside_last = 0;    // spheres inside the zone at the last call, over every rank

  double largest_coefficient = 0.0;    // the largest drag coefficient b of the last call on this rank, N s/m

 private:
  int every;
  double **held;
  bool has_field = false, has_terms = false;
  std::vector<double> nodes, wall, dwall;
  int64_t nz_nodes = 0, nr_nodes = 0;
  Axis z_axis, xi_axis;
  double z_first = 0, z_last = 0, outlet_x = 0, outlet_radius = 0;
  fiberdesign_terms terms{};
  bool has_zone = false;
  fiberdesign_zone zone{};

  void add_zone_pull(int nlocal, const int *mask)
  {
    double **x = atom->x;
    const double *radius = atom->radius;
    double local[4] = {0.0, 0.0, 0.0, 0.0}, total[4];    // count, sum of x, y, z
    for (int i = 0; i < nlocal; i++)
      if ((mask[i] & groupbit) && inside(x[i])) {
        local[0] += 1.0;
        local[1] += x[i][0];
        local[2] += x[i][1];
        local[3] += x[i][2];
      }
    MPI_Allreduce(local, total, 4, MPI_DOUBLE, MPI_SUM, world);
    inside_last = (int) total[0];
    if (inside_last < 2) return;
    const double mx = total[1] / total[0], my = total[2] / total[0], mz = total[3] / total[0];
    for (int i = 0; i < nlocal; i++)
      if ((mask[i] & groupbit) && inside(x[i])) {
        const double gain = zone.gain_per_diameter * 2 * radius[i];
        held[i][0] += gain * (mx - x[i][0]);
        held[i][1] += gain * (my - x[i][1]);
        held[i][2] += gain * (mz - x[i][2]);
      }
  }

  bool inside(const double *p) const
  {
    const double dx = p[0] - zone.centre_x, dy = p[1] - zone.centre_y, dz = p[2] - zone.centre_z;
    return dx * dx + dy * dy + dz * dz < zone.radius_squared;
  }

  static void copy_axis(const fiberdesign_axis &from, Axis &to)
  {
    to.lo = from.lo;
    to.scale = from.scale;
    to.table.assign(from.table, from.table + from.table_size);
    const int64_t intervals = from.last + 1;
    to.upper.assign(from.upper, from.upper + intervals);
    to.left.assign(from.left, from.left + intervals);
    to.inverse_width.assign(from.inverse_width, from.inverse_width + intervals);
    to.last = from.last;
  }

  // u (3), grad p (3), Omega (3) at a point; zero outside the fluid
  void sample(double px, double py, double pz, double *u, double *gp, double *w) const
  {
    for (int k = 0; k < 3; k++) u[k] = gp[k] = w[k] = 0.0;
    const double r = std::sqrt(py * py + pz * pz);
    int64_t i, j;
    double tz, tr;
    z_axis.locate(px, i, tz);
    const double radius = wall[i] + tz * dwall[i];
    if (r > radius || px < z_first || px > z_last) return;
    xi_axis.locate(r / radius, j, tr);
    const double w00 = (1.0 - tz) * (1.0 - tr), w01 = (1.0 - tz) * tr, w10 = tz * (1.0 - tr), w11 = tz * tr;
    const double *a = &nodes[(i * nr_nodes + j) * 5], *b = &nodes[(i * nr_nodes + j + 1) * 5];
    const double *c = &nodes[((i + 1) * nr_nodes + j) * 5], *d = &nodes[((i + 1) * nr_nodes + j + 1) * 5];
    double v[5];
    for (int k = 0; k < 5; k++) v[k] = w00 * a[k] + w01 * b[k] + w10 * c[k] + w11 * d[k];
    const double inverse = r > 0.0 ? 1.0 / r : 0.0, cy = py * inverse, cz = pz * inverse;
    u[0] = v[1];
    u[1] = v[0] * cy;
    u[2] = v[0] * cz;
    gp[0] = v[3];
    gp[1] = v[2] * cy;
    gp[2] = v[2] * cz;
    w[0] = 0.0;
    w[1] = -v[4] * cz;
    w[2] = v[4] * cy;
  }

  void compute(int nlocal, const int *mask)
  {
    double **x = atom->x, **v = atom->v, **omega = atom->omega, **torque = atom->torque;
    const double *radius = atom->radius;
    const double mu = terms.viscosity, rho = terms.fluid_density, rotation = 8.0 * M_PI * terms.rotation_viscosity;
    largest_coefficient = 0.0;
    for (int n = 0; n < nlocal; n++) {
      if (!(mask[n] & groupbit)) continue;
      double px = x[n][0], py = x[n][1], pz = x[n][2];
      if (px > outlet_x) {    // the outlet jet: a straight jet of the outlet's cross-section
        px = outlet_x;
        const double r = std::sqrt(py * py + pz * pz);
        if (r > outlet_radius) {
          py *= outlet_radius / r;
          pz *= outlet_radius / r;
        }
      }
      double u[3], gp[3], w[3];
      sample(px, py, pz, u, gp, w);
      const double a = radius[n], d = 2.0 * a;
      const double wx = u[0] - v[n][0], wy = u[1] - v[n][1], wz = u[2] - v[n][2];
      const double slip = std::sqrt(wx * wx + wy * wy + wz * wz);
      const double re = rho * 1.0 * slip * d / mu;
      const double c = 3.0 * M_PI * mu * d * drag_factor(re);
      if (c > largest_coefficient) largest_coefficient = c;
      const double own = 4.0 / 3.0 * M_PI * a * a * a;
      const double volume = terms.pressure_volume > 0.0 ? terms.pressure_volume : own;
      const double buoyant = terms.buoyant_density * (terms.weight_volume > 0.0 ? terms.weight_volume : own);
      held[n][0] = c * wx - volume * gp[0] + buoyant * terms.gravity[0];
      held[n][1] = c * wy - volume * gp[1] + buoyant * terms.gravity[1];
      held[n][2] = c * wz - volume * gp[2] + buoyant * terms.gravity[2];
      const double k = rotation * a * a * a;
      for (int i = 0; i < 3; i++) torque[n][i] += (double) every * (k * (0.5 * w[i] - omega[n][i]));
    }
    if (has_zone) add_zone_pull(nlocal, mask);
  }
};

}    // namespace LAMMPS_NS

namespace {

FixFiberdesignFluid *find_fix(void *handle, const char *fix_id)
{
  auto lmp = static_cast<LAMMPS *>(handle);
  return dynamic_cast<FixFiberdesignFluid *>(lmp->modify->get_fix_by_id(fix_id));
}

Fix *create_fix(LAMMPS *lmp, int narg, char **arg)
{
  return new FixFiberdesignFluid(lmp, narg, arg);
}

}    // namespace

// ---------------------------------------------------------------- the C interface (ctypes, fiberdesign.plugin)
extern "C" {

typedef void *(factory_v2)(void *, int, char **);

struct plugin_record {    // LAMMPS's lammpsplugin_t (the wheel ships no lammpsplugin.h)
  const char *version, *style, *name, *info, *author;
  union {
    void *v1;
    factory_v2 *v2;
  } creator;
  void *handle;
};

typedef void (*register_function)(plugin_record *, void *);

void lammpsplugin_init(void *lmp, void *handle, void *regfunc)
{
  plugin_record plugin;
  // built against the headers of the very wheel that loads it (fiberdesign.plugin keys the build by it)
  plugin.version = static_cast<LAMMPS *>(lmp)->version;
  plugin.style = "fix";
  plugin.name = "fiberdesign/fluid";
  plugin.info = "fiberdesign's fluid forces on bead-chain fibers";
  plugin.author = "the fiberdesign developers";
  plugin.creator.v2 = (factory_v2 *) &create_fix;
  plugin.handle = handle;
  ((register_function) regfunc)(&plugin, lmp);
}

// 0 on success, 1 when fix_id is no fiberdesign/fluid fix of that instance
int fiberdesign_fluid_set_field(void *lmp, const char *fix_id, const fiberdesign_field *field)
{
  FixFiberdesignFluid *fix = find_fix(lmp, fix_id);
  if (!fix) return 1;
  fix->set_field(*field);
  return 0;
}

int fiberdesign_fluid_set_terms(void *lmp, const char *fix_id, const fiberdesign_terms *terms)
{
  FixFiberdesignFluid *fix = find_fix(lmp, fix_id);
  if (!fix) return 1;
  fix->set_terms(*terms);
  return 0;
}

// zone: the pull, or a null pointer for none
int fiberdesign_fluid_set_zone(void *lmp, const char *fix_id, const fiberdesign_zone *zone)
{
  FixFiberdesignFluid *fix = find_fix(lmp, fix_id);
  if (!fix) return 1;
  fix->set_zone(zone);
  return 0;
}

int fiberdesign_fluid_inside_zone(void *lmp, const char *fix_id)
{
  FixFiberdesignFluid *fix = find_fix(lmp, fix_id);
  return fix ? fix->inside_last : -1;
}

double fiberdesign_fluid_largest_coefficient(void *lmp, const char *fix_id)
{
  FixFiberdesignFluid *fix = find_fix(lmp, fix_id);
  return fix ? fix->largest_coefficient : -1.0;
}
}
