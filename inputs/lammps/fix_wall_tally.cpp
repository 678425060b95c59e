/* The granlmp LAMMPS plugin: fix wall/tally, fix flight/tally and compute stress/xline (further below).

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
#include "group.h"
#include "lammps.h"
#include "memory.h"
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

  // "before": the disks kept this step (local indices, valid until the step's neighbor
  // decision), their half-step velocities A (x, y pairs); read by fix flight/tally
  bool is_before() const { return before; }
  const std::vector<int> &kept() const { return index; }
  const std::vector<double> &kept_a() const { return ahalf; }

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

/* fix flight/tally -- the disks' free flights, tallied inside LAMMPS (no event dump).

     fix ID group flight/tally ID_BEFORE BINS LENGTH [shell S]

   A flight of a disk runs from one event to its next, an event being a contact onset or
   a wall reflection (the paper's definition: a flight ends at any collision, with a disk
   or a wall); its length is the displacement between the two event positions (x, y at
   the end of the step), its bin that of its start x, floor(x BINS / LENGTH) clipped to
   [0, BINS - 1] (granlmp.analysis.measure.bins.bin_index).  The events are those of the
   event dumps of heated_box.in, step for step:

   - a contact onset of disk i at step n: its contact count (compute contact/atom's: the
     neighbors j with |x_i - x_j| <= r_i + r_j) is larger than at step n - 1 (dump_modify
     thresh c_ncontact > LAST).  Two new contacts of one disk in one step are one event, and
     the collision count is half the number of onsets (each onset is counted on both disks);
   - a wall reflection: a disk the walls kicked in this step, |B_x - A_x| + |B_y - A_y| >
     1e-9, with A its half-step velocity before the walls (kept by fix wall/tally before
     ID_BEFORE) and B the velocity the walls left (read here, in post_integrate: this fix
     must be defined after every wall fix);
   - an onset and a wall hit of one disk in one step are one event.

   The contact counts come from a perpetual half neighbor list of the pair style's kind (a
   copy of its list): with newton off a pair with a ghost is on both ranks and each rank
   counts its own disk (as compute contact/atom does), with newton on the ghosts' counts
   are sent back (reverse communication).  Cost: the distance test runs over candidate
   pairs only, the pairs of the list within r_i + r_j + shell (a third of the neighbor
   skin) when the candidates were chosen; they are chosen anew (from the whole list) after
   every neighbor build, at the set-up of a run, and as soon as any local or ghost disk is
   more than 0.45 shell from where it was then (checked every step), so that no other pair
   can be within r_i + r_j: the counts, hence the events, are exactly those of the whole
   list.  With newton off, between two neighbor builds, only the disks of a pair whose
   contact began or ended (or, at a new choice, that were or are in contact) and those the
   walls kept can have an event, and only they are visited, in increasing index (the sums
   keep their order); otherwise every disk is.  shell S sets the shell (>= 0; default a
   third of the skin, as cheap as 0.05 and 0.2 at the input's skin of 0.3, measured);
   shell 0 chooses at every step (the whole list's contacts, every disk visited).  The
   radii must not change during a run.  pair granular keeps no contact history for the
   project's models (hooke or hertz, tangential linear_nohistory), so there are no touch
   flags to read instead.  The count of the previous step, the start
   (x, y) of the current flight and whether it has started, and the step's wall-hit flag
   are per-atom arrays that migrate with the disks (exchange, sorting).  At the set-up of
   every run the counts are taken anew (the dump's first snapshot of a run stores them).

   Global vector, sums over the steps of the current run (reset when a run starts),
   reduced over the ranks when first read (a collective call):
     1            disk-disk collisions (half the contact onsets)
     2 + 3 b      flights completed, started in bin b (b = 0 .. BINS - 1)
     3 + 3 b      the sum of their lengths
     4 + 3 b      the sum of their squared lengths
   Per-atom array (3 columns): the start x, y of the disk's current flight and 1 once it
   has one (0 before its first event); the granlmp engine gathers it for its checkpoint and
   scatters it back on resume, so no restart data is needed. */
class FixFlightTally : public Fix {
 public:
  FixFlightTally(LAMMPS *lmp, int narg, char **arg) : Fix(lmp, narg, arg)
  {
    if (narg != 6 && !(narg == 8 && std::strcmp(arg[6], "shell") == 0))
      error->all(FLERR, "Illegal fix flight/tally command: flight/tally ID_BEFORE BINS LENGTH [shell S]");
    walls_id = arg[3];
    nbins = utils::inumeric(FLERR, arg[4], false, lmp);
    length = utils::numeric(FLERR, arg[5], false, lmp);
    if (nbins < 1) error->all(FLERR, "fix flight/tally: BINS must be >= 1");
    if (!(length > 0.0)) error->all(FLERR, "fix flight/tally: LENGTH must be > 0");
    if (narg == 8) {
      shell_arg = utils::numeric(FLERR, arg[7], false, lmp);
      if (!(shell_arg >= 0.0)) error->all(FLERR, "fix flight/tally: shell S must be >= 0");
    }
    if (!atom->radius_flag) error->all(FLERR, "fix flight/tally requires atom attribute radius");
    scale = nbins / length;
    vector_flag = 1;
    size_vector = 1 + 3 * nbins;
    global_freq = 1;
    extvector = 1;
    peratom_flag = 1;
    size_peratom_cols = 3;
    peratom_freq = 1;
    comm_reverse = 1;
    maxexchange = 5;
    dynamic_group_allow = 0;
    sums.assign(size_vector, 0.0);
    sums_all.assign(size_vector, 0.0);
    grow_arrays(atom->nmax);
    atom->add_callback(Atom::GROW);
    for (int i = 0; i < atom->nlocal; ++i) set_arrays(i);
  }

  ~FixFlightTally() override
  {
    atom->delete_callback(id, Atom::GROW);
    memory->destroy(start);
    memory->destroy(prev);
    memory->destroy(hit);
  }

  int setmask() override { return POST_INTEGRATE | END_OF_STEP; }

  void init() override
  {
    partner = dynamic_cast<FixWallTally *>(modify->get_fix_by_id(walls_id));
    if (!partner || !partner->is_before())
      error->all(FLERR, "fix flight/tally: {} is not a fix wall/tally before", walls_id);
    const auto &fixes = modify->get_fix_list();
    int self = -1;
    for (int k = 0; k < (int) fixes.size(); ++k)
      if (fixes[k] == this) self = k;
    for (int k = 0; k < (int) fixes.size(); ++k)
      if ((utils::strmatch(fixes[k]->style, "^wall/reflect") || fixes[k] == partner) && k > self)
        error->all(FLERR, "fix flight/tally: fix {} ({}) must be defined before fix {}", fixes[k]->id,
                   fixes[k]->style, id);
    if (force->pair == nullptr) error->all(FLERR, "fix flight/tally requires a pair style");
    neighbor->add_request(this, NeighConst::REQ_SIZE);
  }

  void init_list(int, NeighList *ptr) override { list = ptr; }

  void setup(int) override
  {
    chosen_at = -1;    // a run's set-up may move or re-order the disks without a neighbor build
    shell = shell_arg >= 0.0 ? shell_arg : neighbor->skin * SHELL_FRACTION;
    count_contacts();
    for (int i = 0; i < atom->nlocal; ++i) {
      prev[i] = count[i];
      hit[i] = 0.0;
    }
    std::fill(sums.begin(), sums.end(), 0.0);
    reduced = false;
  }

  // after the walls: the disks they kicked in this step
  void post_integrate() override
  {
    double **v = atom->v;
    const std::vector<int> &idx = partner->kept();
    const std::vector<double> &a = partner->kept_a();
    for (int k = 0; k < (int) idx.size(); ++k) {
      const int i = idx[k];
      if (std::fabs(v[i][0] - a[2 * k]) + std::fabs(v[i][1] - a[2 * k + 1]) > HIT_TOLERANCE) hit[i] = 1.0;
    }
  }

  void end_of_step() override
  {
    if (count_contacts()) {
      for (int i = 0; i < atom->nlocal; ++i) visit(i);
    } else {
      // the disks whose count changed and those the walls kept (both ascending), merged; no
      // other disk can have an event (its count is that of the previous step, no wall hit)
      const std::vector<int> &kept = partner->kept();
      const int nc = (int) changed.size(), nk = (int) kept.size();
      int a = 0, b = 0;
      while (a < nc || b < nk) {
        int i;
        if (b == nk || (a < nc && changed[a] < kept[b]))
          i = changed[a++];
        else {
          i = kept[b++];
          if (a < nc && changed[a] == i) ++a;
        }
        visit(i);
      }
    }
    reduced = false;    // on every rank at every step: the reduction is collective
  }

  double compute_vector(int n) override
  {
    if (!reduced) {
      MPI_Allreduce(sums.data(), sums_all.data(), size_vector, MPI_DOUBLE, MPI_SUM, world);
      reduced = true;
    }
    return sums_all[n];
  }

  void grow_arrays(int nmax) override
  {
    memory->grow(start, nmax, 3, "flight/tally:start");
    memory->grow(prev, nmax, "flight/tally:prev");
    memory->grow(hit, nmax, "flight/tally:hit");
    array_atom = start;
  }

  void copy_arrays(int i, int j, int) override
  {
    for (int k = 0; k < 3; ++k) start[j][k] = start[i][k];
    prev[j] = prev[i];
    hit[j] = hit[i];
  }

  void set_arrays(int i) override
  {
    start[i][0] = start[i][1] = start[i][2] = 0.0;
    prev[i] = 0.0;
    hit[i] = 0.0;
  }

  int pack_exchange(int i, double *buf) override
  {
    buf[0] = start[i][0];
    buf[1] = start[i][1];
    buf[2] = start[i][2];
    buf[3] = prev[i];
    buf[4] = hit[i];
    return 5;
  }

  int unpack_exchange(int nlocal, double *buf) override
  {
    start[nlocal][0] = buf[0];
    start[nlocal][1] = buf[1];
    start[nlocal][2] = buf[2];
    prev[nlocal] = buf[3];
    hit[nlocal] = buf[4];
    return 5;
  }

  int pack_reverse_comm(int n, int first, double *buf) override
  {
    for (int i = first; i < first + n; ++i) *buf++ = count[i];
    return n;
  }

  void unpack_reverse_comm(int n, int *which, double *buf) override
  {
    for (int k = 0; k < n; ++k) count[which[k]] += buf[k];
  }

  double memory_usage() override
  {
    return 5.0 * sizeof(double) * atom->nmax + sizeof(double) * (count.capacity() + xchosen.capacity()) +
           sizeof(Pair) * pairs.capacity() + sizeof(int) * changed.capacity() + touch.capacity();
  }

 private:
  static constexpr double HIT_TOLERANCE = 1.0e-9;    // as granlmp.lammps.events.HIT_TOLERANCE
  std::string walls_id;
  FixWallTally *partner = nullptr;
  NeighList *list = nullptr;
  int nbins = 1;
  double length = 1.0, scale = 1.0;
  double **start = nullptr;    // per atom: x, y of the current flight's start; 1 once started
  double *prev = nullptr;      // per atom: contact count at the previous step
  double *hit = nullptr;       // per atom: 1 if a wall kicked it in this step
  std::vector<double> count;   // contact count of every local and ghost atom, this step
  // candidate pairs: (i, j) of the list within r_i + r_j + shell when chosen, every atom's
  // x, y, z then, and when (the neighbor build it followed)
  static constexpr double SHELL_FRACTION = 1.0 / 3.0;    // shell = SHELL_FRACTION skin
  static constexpr double SHELL_TRIGGER = 0.45;          // choose anew past SHELL_TRIGGER shell
  double shell = 0.1;
  double shell_arg = -1.0;    // the shell keyword's S; < 0: SHELL_FRACTION skin
  struct Pair {
    int i, j;
    double radsq;    // (r_i + r_j)^2
  };
  std::vector<Pair> pairs;
  std::vector<int> changed;
  std::vector<char> touch;    // per candidate pair: in contact at the last count
  std::vector<double> xchosen;
  bigint chosen_at = -1;
  int chosen_nlocal = -1, chosen_nall = -1;
  std::vector<double> sums, sums_all;
  bool reduced = false;

  // the event test of local disk i at the end of the step: an onset or a wall hit ends its
  // flight and starts the next
  void visit(int i)
  {
    if (!(atom->mask[i] & groupbit)) return;
    double **x = atom->x;
    const bool onset = count[i] > prev[i];
    prev[i] = count[i];
    if (onset) sums[0] += 0.5;
    if (onset || hit[i] != 0.0) {
      if (start[i][2] != 0.0) {
        const double len = std::hypot(x[i][0] - start[i][0], x[i][1] - start[i][1]);
        int b = (int) std::floor(start[i][0] * scale);
        b = b < 0 ? 0 : (b >= nbins ? nbins - 1 : b);
        sums[1 + 3 * b] += 1.0;
        sums[2 + 3 * b] += len;
        sums[3 + 3 * b] += len * len;
      }
      start[i][0] = x[i][0];
      start[i][1] = x[i][1];
      start[i][2] = 1.0;
    }
    hit[i] = 0.0;
  }

  // whether the candidates must be chosen anew: 0 no; 1 a disk (local or ghost) is more
  // than SHELL_TRIGGER shell from where it was then (the same atoms, the same indices); 2 a
  // neighbor build, other atom counts or a new run (the indices may have changed)
  int stale_candidates(int nlocal, int nall)
  {
    if (chosen_at < 0 || neighbor->lastcall != chosen_at || nlocal != chosen_nlocal || nall != chosen_nall)
      return 2;
    if (nall == 0) return 0;
    const double *xc = atom->x[0];    // LAMMPS allocates x as one block, 3 doubles per atom
    const double *x0 = xchosen.data();
    const double trigger = SHELL_TRIGGER * shell, trigger_sq = trigger * trigger;
    constexpr int CHUNK = 3 * 256;    // a branch-free maximum over a chunk, then one test
    for (int k0 = 0; k0 < 3 * nall; k0 += CHUNK) {
      const int k1 = std::min(3 * nall, k0 + CHUNK);
      double worst = 0.0;
      for (int k = k0; k < k1; k += 3) {
        const double dx = xc[k] - x0[k], dy = xc[k + 1] - x0[k + 1], dz = xc[k + 2] - x0[k + 2];
        const double d = dx * dx + dy * dy + dz * dz;
        worst = d > worst ? d : worst;
      }
      if (worst > trigger_sq) return 1;
    }
    return 0;
  }

  // the candidate pairs (i, j) of the list within r_i + r_j + shell and every atom's position now
  void choose_candidates(int nall)
  {
    double **x = atom->x;
    const double *radius = atom->radius;
    pairs.clear();
    for (int ii = 0; ii < list->inum; ++ii) {
      const int i = list->ilist[ii];
      const double xi = x[i][0], yi = x[i][1], zi = x[i][2], ri = radius[i] + shell;
      const int *jlist = list->firstneigh[i];
      const int jnum = list->numneigh[i];
      for (int jj = 0; jj < jnum; ++jj) {
        const int j = jlist[jj] & NEIGHMASK;
        const double dx = xi - x[j][0], dy = yi - x[j][1], dz = zi - x[j][2];
        const double reach = ri + radius[j];
        if (dx * dx + dy * dy + dz * dz <= reach * reach) {
          const double radsum = radius[i] + radius[j];
          pairs.push_back({i, j, radsum * radsum});
        }
      }
    }
    touch.assign(pairs.size(), 0);
    if (nall > 0)
      xchosen.assign(x[0], x[0] + 3 * (size_t) nall);
    else
      xchosen.clear();
    chosen_at = neighbor->lastcall;
    chosen_nlocal = atom->nlocal;
    chosen_nall = nall;
  }

  // compute contact/atom's count: neighbors within r_i + r_j (<=), tallied for both disks
  // (over the candidate pairs: no other pair can be in contact).  With newton off only the
  // local disks' counts are kept (a pair with a ghost is also on the ghost's own rank, which
  // counts it there), and between two neighbor builds they are updated (changed: the disks
  // concerned, ascending): by the pairs whose contact began or ended, or, when the
  // candidates are chosen anew, counted again for the disks in contact before or now.  With
  // newton on they are counted anew and the ghosts' are sent back.  Returns true when every
  // disk is to be visited (after a neighbor build or a new run: the indices may have
  // changed; newton on).
  bool count_contacts()
  {
    const int nlocal = atom->nlocal, nall = nlocal + atom->nghost, newton = force->newton_pair;
    const int nkept = newton ? nall : nlocal;
    const int *mask = atom->mask;
    const bool everyone = group->bitmask[0] == groupbit;    // group all: no mask to test
    const int why = stale_candidates(nlocal, nall);
    const bool all = why == 2 || newton, fresh = why != 0 || newton;
    changed.clear();
    if (why == 1 && !newton) {
      // the same disks: those in contact at the last count start again from 0
      for (int k = 0; k < (int) pairs.size(); ++k) {
        if (!touch[k]) continue;
        const int i = pairs[k].i, j = pairs[k].j;
        if (everyone || (mask[i] & groupbit)) {
          count[i] = 0.0;
          changed.push_back(i);
        }
        if (j < nkept && (everyone || (mask[j] & groupbit))) {
          count[j] = 0.0;
          changed.push_back(j);
        }
      }
    }
    if (why) choose_candidates(nall);
    if (all) count.assign(nkept, 0.0);
    const double *x = nall > 0 ? atom->x[0] : nullptr;    // one block, 3 doubles per atom
    const int np = (int) pairs.size();
    for (int k = 0; k < np; ++k) {
      const int i = pairs[k].i, j = pairs[k].j;
      const double *xi = x + 3 * i, *xj = x + 3 * j;
      const double dx = xi[0] - xj[0], dy = xi[1] - xj[1], dz = xi[2] - xj[2];
      const char in = dx * dx + dy * dy + dz * dz <= pairs[k].radsq;
      if (fresh) {
        touch[k] = in;
        if (!in) continue;
        if (everyone || (mask[i] & groupbit)) {    // as compute contact/atom (its group2 all)
          count[i] += 1.0;
          if (!all) changed.push_back(i);
        }
        if (j < nkept && (everyone || (mask[j] & groupbit))) {
          count[j] += 1.0;
          if (!all) changed.push_back(j);
        }
      } else if (in != touch[k]) {
        touch[k] = in;
        const double step = in ? 1.0 : -1.0;
        if (everyone || (mask[i] & groupbit)) {
          count[i] += step;
          changed.push_back(i);
        }
        if (j < nkept && (everyone || (mask[j] & groupbit))) {
          count[j] += step;
          changed.push_back(j);
        }
      }
    }
    if (newton) comm->reverse_comm(this);
    std::sort(changed.begin(), changed.end());
    changed.erase(std::unique(changed.begin(), changed.end()), changed.end());
    return all;
  }
};

Fix *flight_tally_creator(LAMMPS *lmp, int narg, char **arg)
{
  return new FixFlightTally(lmp, narg, arg);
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
  add_style(lmp, handle, regfunc, "fix", "flight/tally",
            "fix flight/tally: free flights between collisions, binned (granlmp)", (void *) &flight_tally_creator);
}

// granlmp registers the styles in each LAMMPS instance directly: LAMMPS's plugin list is
// global to the process and ignores a second load, so a second instance would lack them
extern "C" int granlmp_register_wall_tally(void *lmp)
{
  (*static_cast<LAMMPS *>(lmp)->modify->fix_map)["wall/tally"] = &wall_tally_creator;
  (*static_cast<LAMMPS *>(lmp)->modify->fix_map)["flight/tally"] = &flight_tally_creator;
  (*static_cast<LAMMPS *>(lmp)->modify->compute_map)["stress/xline"] = &stress_xline_creator;
  return 0;
}
