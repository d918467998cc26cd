#include "trajectory.h"

#include <math.h>

namespace zrob {

static const float TWO_PI_F = 6.283185307179586f;

float stroke_bound(const Stroke& a, const Stroke& b) {
    float ha = 0.5f / a.f, hb = 0.5f / b.f;
    float gap_lo = a.time + ha, gap_hi = b.time - hb;
    if (gap_lo <= gap_hi) return 0.5f * (gap_lo + gap_hi);
    return a.time + (b.time - a.time) * ha / (ha + hb);
}

void stroke_eval(const Stroke& s, float t, float* angle, float* velocity) {
    float tau = t - s.time;
    float half = 0.5f / s.f;
    if (fabsf(tau) <= half) {
        float w = TWO_PI_F * s.f;
        float x = w * tau;
        *angle = s.B - s.A * cosf(x);
        *velocity = s.A * w * sinf(x);
    } else {
        *angle = s.B + s.A;
        *velocity = 0.0f;
    }
}

ArmState roll_eval(const Roll& r, uint8_t arm, float t) {
    float ph = arm ? r.phase : 0.0f;
    ArmState st;
    st.stroke = -1;
    if (t >= r.t0 && t <= r.t0 + r.duration) {
        float w = TWO_PI_F * r.f[arm];
        float x = w * (t - r.t0) + ph;
        st.angle = r.B[arm] + r.A[arm] * cosf(x);
        st.velocity = -r.A[arm] * w * sinf(x);
    } else {
        st.angle = r.B[arm] + r.A[arm] * cosf(ph);
        st.velocity = 0.0f;
    }
    return st;
}

static ArmState make_state(const Stroke* strokes, int16_t k, float hold, float t) {
    ArmState st;
    st.stroke = k;
    if (k < 0) {
        st.angle = hold;
        st.velocity = 0.0f;
    } else {
        stroke_eval(strokes[k], t, &st.angle, &st.velocity);
    }
    return st;
}

ArmState evaluate_arm(const Stroke* strokes, uint16_t n, uint8_t arm, float hold, float t) {
    int16_t k = -1;
    for (uint16_t i = 0; i < n; ++i) {
        if (strokes[i].arm != arm) continue;
        if (k >= 0 && t < stroke_bound(strokes[k], strokes[i])) break;  // searchsorted 'right'
        k = (int16_t)i;
    }
    return make_state(strokes, k, hold, t);
}

int16_t ArmCursor::next_of_arm(int16_t from) const {
    for (uint16_t i = (uint16_t)(from + 1); i < n_; ++i)
        if (strokes_[i].arm == arm_) return (int16_t)i;
    return -1;
}

void ArmCursor::begin(const Stroke* strokes, uint16_t n, uint8_t arm, float hold) {
    strokes_ = strokes;
    n_ = n;
    arm_ = arm;
    hold_ = hold;
    k_ = next_of_arm(-1);
    next_ = k_ >= 0 ? next_of_arm(k_) : -1;
    if (next_ >= 0) bound_ = stroke_bound(strokes_[k_], strokes_[next_]);
    last_t_ = -INFINITY;
}

ArmState ArmCursor::at(float t) {
    if (t < last_t_) begin(strokes_, n_, arm_, hold_);
    last_t_ = t;
    while (next_ >= 0 && t >= bound_) {
        k_ = next_;
        next_ = next_of_arm(k_);
        if (next_ >= 0) bound_ = stroke_bound(strokes_[k_], strokes_[next_]);
    }
    return make_state(strokes_, k_, hold_, t);
}

}  // namespace zrob
