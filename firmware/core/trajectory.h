// Trajectory evaluation of one arm, exactly like zrob_imrl.trajectory.Plan.evaluate
// (docs/trajectory.md), in float.
//
// Stroke k of an arm owns the time around its lowest point `time`; consecutive strokes
// of the arm hand over at bounds[k]: the middle of the rest between them, or, where they
// overlap, the overlap split in proportion to their half periods.  Within
// |tau| <= 1/(2f) of its stroke (tau = t - time) the arm follows B - A cos(2 pi f tau)
// with velocity A w sin(w tau), else it holds B + A.  An arm without strokes holds `hold`.
#ifndef ZROB_TRAJECTORY_H
#define ZROB_TRAJECTORY_H

#include <stdint.h>

namespace zrob {

struct Stroke {  // one PLAN_STROKES record (17 bytes on the wire)
    uint8_t arm;
    float time;  // s, pattern time of the lowest point
    float f;     // Hz
    float A;     // rad
    float B;     // rad
};

struct ArmState {
    float angle;     // rad
    float velocity;  // rad/s
    int16_t stroke;  // index (into the stroke array) of the owning stroke, -1 = hold
};

// A Table 1 roll of two arms (zrob_imrl.trajectory.RollPlan, PLAN_ROLL): arm 0 follows
// B[0] + A[0] cos(2 pi f[0] (t - t0)), arm 1 B[1] + A[1] cos(2 pi f[1] (t - t0) + phase),
// for t0 <= t <= t0 + duration; outside, each holds its start angle B + A cos(phase).
struct Roll {
    float t0, duration;
    float f[2], A[2], B[2];
    float phase;
};
ArmState roll_eval(const Roll& r, uint8_t arm, float t);

// Hand-over time between two consecutive strokes a, b (a.time < b.time) of one arm.
float stroke_bound(const Stroke& a, const Stroke& b);

// Evaluate `arm` at pattern time t.  `strokes` are all strokes of the plan in time order
// (other arms' strokes are skipped).  O(n) per call; see ArmCursor for playback.
ArmState evaluate_arm(const Stroke* strokes, uint16_t n, uint8_t arm, float hold, float t);

// Angle and velocity of stroke s at time t (no boundary rule).
void stroke_eval(const Stroke& s, float t, float* angle, float* velocity);

// Playback helper for non-decreasing t: amortised O(1) per step.  Gives the same result
// as evaluate_arm; a t earlier than the previous call restarts the search.
class ArmCursor {
public:
    ArmCursor() : strokes_(0), n_(0), arm_(0), hold_(0.0f), k_(-1), next_(-1), bound_(0.0f), last_t_(0.0f) {}
    void begin(const Stroke* strokes, uint16_t n, uint8_t arm, float hold);
    ArmState at(float t);

private:
    int16_t next_of_arm(int16_t from) const;  // first index > from with this arm, -1 if none
    const Stroke* strokes_;
    uint16_t n_;
    uint8_t arm_;
    float hold_;
    int16_t k_;     // current owning stroke (-1: arm has no strokes)
    int16_t next_;  // next stroke of the arm after k_, -1 if none
    float bound_;   // hand-over k_ -> next_
    float last_t_;
};

}  // namespace zrob

#endif
