/* The granlmp LAMMPS plugin: fix wall/tally and compute stress/xline (further below).

   fix wall/tally -- what the reflecting walls of heated_box.in give to the disks, tallied exactly.

   A LAMMPS plugin (granlmp builds it with granlmp.lammps.plugin; by hand:
   c++ -O2 -shared -fPIC -I<lammps>/include/lammps -I<mpi include> fix_wall_tally.cpp
       -o wall_tally_plugin.so, then "plugin load wall_tally_plugin.so" in the input).

   fix reflect/stochastic and fix wall/reflect move a disk that crossed a wall back
   inside and change its velocity; they apply no force and report nothing.  Two
   instances of this fix bracket them in the fix list (every fix acts in post_integrate
   in the order the fixes were defined, and nothing else moves an atom in between):

     fix ID_before all wall/tally before XLO XHI YLO YHI
     fix heat ... wall/reflect/stochastic ... xlo XLO ...
     fix box  ... wall/reflect xhi XHI ylo YLO yhi YHI ...
     fix ID all wall/tally after ID_before

   "before" keeps, for every disk beyond a wall after the drift (x < XLO, x > XHI,
   y < YLO or y > YHI: exactly the disks the walls act on in this step), its half-step
   velocity A = v(n) + f(n) dt/2; "after" reads the velocity B the walls left it
   with.  B - A is the wall's kick, exactly.  Sums over the disks and the steps of the
   current run (reset when a run starts), the global vector of the "after" fix:

     1  energy the xlo wall gave:  sum of (|B|^2 - |A|^2)/2 over its hits (x, y only)
     2  hits on the xlo wall
     3  momentum the xhi wall received:  sum of A_x - B_x
     4  the same over the hits with |y - (YLO+YHI)/2| <= (YHI-YLO+1)/4 (after the step)
     5  momentum the ylo and yhi walls received:  sum of |B_y - A_y|, leaving out the
        disks the xlo wall re-emitted in the same step (a stochastic wall redraws v_y)
     6  hits on the xhi wall
     7  hits on the ylo and yhi walls (as counted in 5)

   The sums are reduced over the MPI ranks when the vector is first read after a step
   (a collective call: every rank reads it, as the granlmp engine does).

   Cost: work for the disks near a wall only.  "before" keeps a list of the local disks
   within the neighbor skin of a wall, made anew whenever LAMMPS rebuilds its neighbor
   lists (which is also when disks change rank or are re-sorted): with "neigh_modify
   every 1 delay 0 check yes" a rebuild comes before any disk has moved more than half
   the skin (plus one step's drift) since the last, so no other disk can reach a wall in
   between.  With other neigh_modify settings every disk is checked every step. */

#include "atom.h"
#include "comm.h"
#include "compute.h"
#include "domain.h"
#include "error.h"
#include "fix.h"
#include "force.h"
#include "lammps.h"
#include "modify.h"
#include "neigh_list.h"
#include "neighbor.h"
#include "pair.h"
#include "update.h"
#include "utils.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#if __has_include("lammpsplugin.h")
#include "lammpsplugin.h"
#else
// the plugin record of LAMMPS's src/lammpsplugin.h (not in every installed header set)
extern "C" {
typedef void *(lammpsplugin_factory1)(void *);
typedef void *(lammpsplugin_factory2)(void *, int, char **);
typedef struct {
  const char *version;
  const char *style;
  const char *name;
  const char *info;
  const char *author;
  union {
    lammpsplugin_factory1 *v1;
    lammpsplugin_factory2 *v2;
  } creator;
  void *handle;
} lammpsplugin_t;
typedef void (*lammpsplugin_regfunc)(lammpsplugin_t *, void *);
}
#endif

using namespace LAMMPS_NS;
using namespace FixConst;

namespace {

constexpr int NSUM = 7;
constexpr int XLO = 1, XHI = 2, YSIDE = 4;

class FixWallTally : public Fix {
 public:
  FixWallTally(LAMMPS *lmp, int narg, char **arg) : Fix(lmp, narg, arg)
  {
    if (narg < 4) error->all(FLERR, "Illegal fix wall/tally command: before XLO XHI YLO YHI | after ID");
    std::string role = arg[3];
    if (role == "before") {
      if (narg != 8) error->all(FLERR, "Illegal fix wall/tally before command: before XLO XHI YLO YHI");
      before = true;
      for (int k = 0; k < 4; ++k) bound[k] = utils::numeric(FLERR, arg[4 + k], false, lmp);
    } else if (role == "after") {
      if (narg != 5) error->all(FLERR, "Illegal fix wall/tally after command: after ID_BEFORE");
      before = false;
      partner_id = arg[4];
      vector_flag = 1;
      size_vector = NSUM;
      global_freq = 1;
      extvector = 1;
    } else
      error->all(FLERR, "Illegal fix wall/tally command: the role must be before or after");
    dynamic_group_allow = 0;
    std::memset(sums, 0, sizeof(sums));
    std::memset(sums_all, 0, sizeof(sums_all));
  }

  int setmask() override { return POST_INTEGRATE; }

  void init() override
  {
    if (before) {
      near_only = neighbor->every == 1 && neighbor->delay == 0 && neighbor->dist_check == 1;
      listed_at = -1;
      return;
    }
    partner = dynamic_cast<FixWallTally *>(modify->get_fix_by_id(partner_id));
    if (!partner || !partner->before)
      error->all(FLERR, "fix wall/tally after: {} is not a fix wall/tally before", partner_id);
    // every reflecting wall must act between the two
    int ib = -1, ia = -1;
    const auto &fixes = modify->get_fix_list();
    for (int k = 0; k < (int) fixes.size(); ++k) {
      if (fixes[k] == partner) ib = k;
      if (fixes[k] == this) ia = k;
    }
    for (int k = 0; k < (int) fixes.size(); ++k)
      if (utils::strmatch(fixes[k]->style, "^wall/reflect") && !(ib < k && k < ia))
        error->all(FLERR, "fix wall/tally: fix {} ({}) must be defined between fix {} and fix {}",
                   fixes[k]->id, fixes[k]->style, partner->id, id);
    const double *b = partner->bound;
    ymid = 0.5 * (b[2] + b[3]);
    yquarter = 0.25 * (b[3] - b[2] + 1.0);
  }

  void setup(int) override
  {
    std::memset(sums, 0, sizeof(sums));
    reduced = false;
    listed_at = -1;    // the set-up of a run may re-order the disks without a new build step
  }

  void post_integrate() override
  {
    if (before)
      keep_crossing();
    else
      tally();
  }

  double compute_vector(int n) override
  {
    if (!reduced) {
      MPI_Allreduce(sums, sums_all, NSUM, MPI_DOUBLE, MPI_SUM, world);
      reduced = true;
    }
    return sums_all[n];
  }

  double memory_usage() override
  {
    return before ? (2.0 * sizeof(int) + 2.0 * sizeof(double)) * index.capacity() + sizeof(int) * near.capacity()
                  : 0.0;
  }

 private:
  bool before = true;
  std::string partner_id;
  FixWallTally *partner = nullptr;
  double bound[4] = {0.0, 0.0, 0.0, 0.0};    // XLO XHI YLO YHI
  double ymid = 0.0, yquarter = 0.0;
  std::vector<int> near;           // "before": local disks within the skin of a wall
  bigint listed_at = -1;            // the neighbor build near was made after
  int listed_nlocal = -1;
  bool near_only = false;           // false: check every disk every step
  std::vector<int> index, which;    // "before": local index and walls crossed of each disk kept
  std::vector<double> ahalf;        // "before": its A_x, A_y
  double sums[NSUM], sums_all[NSUM];
  bool reduced = false;

  // "before": the disks near a wall, anew after every neighbor build
  void list_near()
  {
    double **x = atom->x;
    const int nlocal = atom->nlocal;
    const double m = near_only ? neighbor->skin : INFINITY;
    const double xlo = bound[0] + m, xhi = bound[1] - m, ylo = bound[2] + m, yhi = bound[3] - m;
    near.clear();
    for (int i = 0; i < nlocal; ++i) {
      const double xi = x[i][0], yi = x[i][1];
      if (xi >= xlo && xi <= xhi && yi >= ylo && yi <= yhi) continue;
      near.push_back(i);
    }
    listed_at = neighbor->lastcall;
    listed_nlocal = nlocal;
  }

  // "before": the disks beyond a wall, their A and the walls they crossed
  void keep_crossing()
  {
    if (!near_only || neighbor->lastcall != listed_at || atom->nlocal != listed_nlocal) list_near();
    double **x = atom->x, **v = atom->v;
    const int *mask = atom->mask;
    const double xlo = bound[0], xhi = bound[1], ylo = bound[2], yhi = bound[3];
    index.clear();
    which.clear();
    ahalf.clear();
    for (const int i : near) {
      const double xi = x[i][0], yi = x[i][1];
      if (xi >= xlo && xi <= xhi && yi >= ylo && yi <= yhi) continue;
      if (!(mask[i] & groupbit)) continue;
      const int w = (xi < xlo ? XLO : 0) | (xi > xhi ? XHI : 0) | ((yi < ylo || yi > yhi) ? YSIDE : 0);
      index.push_back(i);
      which.push_back(w);
      ahalf.push_back(v[i][0]);
      ahalf.push_back(v[i][1]);
    }
  }

  // "after": the kicks B - A of the disks "before" kept
  void tally()
  {
    double **x = atom->x, **v = atom->v;
    const std::vector<int> &idx = partner->index, &wh = partner->which;
    const std::vector<double> &a = partner->ahalf;
    const int m = (int) idx.size();
    reduced = false;    // on every rank at every step: the reduction is collective
    for (int k = 0; k < m; ++k) {
      const int i = idx[k], w = wh[k];
      const double ax = a[2 * k], ay = a[2 * k + 1], bx = v[i][0], by = v[i][1];
      if (w & XLO) {
        sums[0] += 0.5 * (bx * bx + by * by - ax * ax - ay * ay);
        sums[1] += 1.0;
      }
      if (w & XHI) {
        sums[2] += ax - bx;
        if (std::fabs(x[i][1] - ymid) <= yquarter) sums[3] += ax - bx;
        sums[5] += 1.0;
      }
      if ((w & YSIDE) && !(w & XLO)) {
        sums[4] += std::fabs(by - ay);
        sums[6] += 1.0;
      }
    }
  }
};

Fix *wall_tally_creator(LAMMPS *lmp, int narg, char **arg)
{
  return new FixWallTally(lmp, narg, arg);
}

/* compute stress/xline -- the collisional P_xx(x) of compute stress/cartesian (1-d, in x:
   column pcxx), the same line contour of each pair's f dx^2 between the two centres, from
   a copy of the pair style's own neighbor list.  compute stress/cartesian asks for a
   plain occasional half list, which pair granular's (a "size" list) cannot be copied
   into, so it bins and builds one of its own at every call; this compute asks for the
   same kind of list as the pair style and gets a copy.

     compute ID group stress/xline WIDTH

   WIDTH as for compute stress/cartesian x WIDTH: int(Lx/WIDTH) bins, widened to fill the
   box.  Global vector, one value per bin: sum over the pairs of fpair dx^2 times the
   fraction of the segment in the bin, over the bin's volume (bin width x Ly x Lz). */
class ComputeStressXLine : public Compute {
 public:
  ComputeStressXLine(LAMMPS *lmp, int narg, char **arg) : Compute(lmp, narg, arg)
  {
    if (narg != 4) error->all(FLERR, "Illegal compute stress/xline command: stress/xline WIDTH");
    if (domain->triclinic) error->all(FLERR, "compute stress/xline requires an orthogonal box");
    if (domain->xperiodic) error->all(FLERR, "compute stress/xline requires a non-periodic x");
    const double width = utils::numeric(FLERR, arg[3], false, lmp);
    const double lx = domain->boxhi[0] - domain->boxlo[0];
    if (width <= 0.0 || width > lx) error->all(FLERR, "compute stress/xline: WIDTH must be in (0, Lx]");
    nbins = (int) (lx / width);
    bin_width = lx / nbins;
    inv_volume = 1.0 / (bin_width * (domain->boxhi[1] - domain->boxlo[1]) * (domain->boxhi[2] - domain->boxlo[2]));
    vector_flag = 1;
    size_vector = nbins;
    extvector = 0;
    local.assign(nbins, 0.0);
    total.assign(nbins, 0.0);
    vector = total.data();
  }

  void init() override
  {
    if (force->pair == nullptr || force->pair->single_enable == 0)
      error->all(FLERR, "compute stress/xline needs a pair style with single()");
    neighbor->add_request(this, NeighConst::REQ_OCCASIONAL |
                                    (force->pair->finitecutflag ? NeighConst::REQ_SIZE : 0));
  }

  void init_list(int, NeighList *ptr) override { list = ptr; }

  void compute_vector() override
  {
    invoked_vector = update->ntimestep;
    neighbor->build_one(list);
    double **x = atom->x;
    const tagint *tag = atom->tag;
    const int *type = atom->type, *mask = atom->mask;
    const int nlocal = atom->nlocal, newton_pair = force->newton_pair;
    const double xlo = domain->boxlo[0];
    double *special_coul = force->special_coul, *special_lj = force->special_lj;
    double **cutsq = force->pair->cutsq;
    std::fill(local.begin(), local.end(), 0.0);
    for (int ii = 0; ii < list->inum; ++ii) {
      const int i = list->ilist[ii];
      if (!(mask[i] & groupbit)) continue;
      const int *jlist = list->firstneigh[i];
      for (int jj = 0; jj < list->numneigh[i]; ++jj) {
        int j = jlist[jj];
        const double factor_lj = special_lj[sbmask(j)], factor_coul = special_coul[sbmask(j)];
        j &= NEIGHMASK;
        if (!(mask[j] & groupbit)) continue;
        // newton off: a pair with a ghost is on two ranks; keep it on one (as compute stress/cartesian)
        if (newton_pair == 0 && j >= nlocal) {
          if (tag[i] > tag[j]) {
            if ((tag[i] + tag[j]) % 2 == 0) continue;
          } else if (tag[i] < tag[j]) {
            if ((tag[i] + tag[j]) % 2 == 1) continue;
          } else {
            if (x[j][2] < x[i][2]) continue;
            if (x[j][2] == x[i][2]) {
              if (x[j][1] < x[i][1]) continue;
              if (x[j][1] == x[i][1] && x[j][0] < x[i][0]) continue;
            }
          }
        }
        const double delx = x[j][0] - x[i][0], dely = x[j][1] - x[i][1], delz = x[j][2] - x[i][2];
        const double rsq = delx * delx + dely * dely + delz * delz;
        if (rsq >= cutsq[type[i]][type[j]]) continue;
        double fpair = 0.0;
        force->pair->single(i, j, type[i], type[j], rsq, factor_coul, factor_lj, fpair);
        if (fpair != 0.0) spread(fpair * delx * delx, x[i][0] - xlo, delx);
      }
    }
    for (double &t : local) t *= inv_volume;
    MPI_Allreduce(local.data(), total.data(), nbins, MPI_DOUBLE, MPI_SUM, world);
  }

  double memory_usage() override { return 2.0 * sizeof(double) * nbins; }

 private:
  int nbins = 1;
  double bin_width = 1.0, inv_volume = 1.0;
  std::vector<double> local, total;
  NeighList *list = nullptr;

  // value times the fraction of the segment [xi, xi + dx] in each bin (ends beyond the box
  // go to the end bins)
  void spread(double value, double xi, double dx)
  {
    int bin = (int) std::floor(xi / bin_width);
    const int step = dx > 0.0 ? 1 : -1;
    double la = 0.0;
    while (la < 1.0) {
      double lb = 1.0;
      if (dx != 0.0) lb = ((dx > 0.0 ? bin + 1 : bin) * bin_width - xi) / dx;
      if (lb > 1.0) lb = 1.0;
      if (lb < la) lb = la;
      local[bin < 0 ? 0 : (bin >= nbins ? nbins - 1 : bin)] += value * (lb - la);
      la = lb;
      bin += step;
    }
  }
};

Compute *stress_xline_creator(LAMMPS *lmp, int narg, char **arg)
{
  return new ComputeStressXLine(lmp, narg, arg);
}

}    // namespace

// "plugin load" (a plain lmp run) registers the styles through LAMMPS's plugin list
static void add_style(void *lmp, void *handle, void *regfunc, const char *style, const char *name,
                      const char *info, void *creator)
{
  lammpsplugin_t plugin;
  plugin.version = static_cast<LAMMPS *>(lmp)->version;
  plugin.style = style;
  plugin.name = name;
  plugin.info = info;
  plugin.author = "granlmp";
  plugin.creator.v2 = (lammpsplugin_factory2 *) creator;
  plugin.handle = handle;
  (*(lammpsplugin_regfunc) regfunc)(&plugin, lmp);
}

extern "C" void lammpsplugin_init(void *lmp, void *handle, void *regfunc)
{
  add_style(lmp, handle, regfunc, "compute", "stress/xline",
            "compute stress/xline: collisional P_xx(x), line contour (granlmp)", (void *) &stress_xline_creator);
  add_style(lmp, handle, regfunc, "fix", "wall/tally",
            "fix wall/tally: exact wall kicks of reflecting walls (granlmp)", (void *) &wall_tally_creator);
}

// granlmp registers the styles in each LAMMPS instance directly: LAMMPS's plugin list is
// global to the process and ignores a second load, so a second instance would lack them
extern "C" int granlmp_register_wall_tally(void *lmp)
{
  (*static_cast<LAMMPS *>(lmp)->modify->fix_map)["wall/tally"] = &wall_tally_creator;
  (*static_cast<LAMMPS *>(lmp)->modify->compute_map)["stress/xline"] = &stress_xline_creator;
  return 0;
}
