// The shared test vectors tests/vectors/*.json (via the generated build/vectors.h):
// the same checks tests/test_vectors.py runs against the Python code.
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "cobs.h"
#include "crc16.h"
#include "frame.h"
#include "mit.h"
#include "runner.h"
#include "trajectory.h"
#include "vectors.h"

using namespace zrob;

static bool same(const Bytes& b, const uint8_t* p, size_t n) { return b.n == n && (n == 0 || memcmp(b.p, p, n) == 0); }

// One computed sample against its vector: checked, and the largest errors tracked.
struct SampleStats {
    size_t total;
    double max_da, max_dv;
    SampleStats() : total(0), max_da(0.0), max_dv(0.0) {}
    void check(const char* name, const TrajSample& s, const ArmState& a) {
        double da = fabs(a.angle - s.angle), dv = fabs(a.velocity - s.velocity);
        CHECKF(da <= TRAJ_ANGLE_TOL && dv <= TRAJ_VELOCITY_TOL, "%s arm %d t %.9g: angle %.7g vs %.7g, velocity %.6g vs %.6g",
               name, s.arm, s.t, a.angle, s.angle, a.velocity, s.velocity);
        if (da > max_da) max_da = da;
        if (dv > max_dv) max_dv = dv;
        ++total;
    }
    void print(const char* what) const {
        printf("     %zu %s, max |angle error| %.2e rad (tol %.0e), max |velocity error| %.2e rad/s (tol %.0e)\n",
               total, what, max_da, (double)TRAJ_ANGLE_TOL, max_dv, (double)TRAJ_VELOCITY_TOL);
    }
};

TEST(vectors_trajectory) {
    SampleStats st;
    for (size_t i = 0; i < N_OF(TRAJ_PLANS); ++i) {
        const TrajPlanVec& p = TRAJ_PLANS[i];
        for (uint16_t j = 0; j < p.n_samples; ++j) {
            const TrajSample& s = p.samples[j];
            st.check(p.name, s, evaluate_arm(p.strokes, p.n_strokes, s.arm, p.hold[s.arm], s.t));
        }
    }
    st.print("samples");
    CHECK(st.total > 1000);
}

TEST(vectors_trajectory_cursor) {  // playback in time order gives the same angles
    for (size_t i = 0; i < N_OF(TRAJ_PLANS); ++i) {
        const TrajPlanVec& p = TRAJ_PLANS[i];
        for (uint8_t arm = 0; arm < p.n_arms; ++arm) {
            ArmCursor c;
            c.begin(p.strokes, p.n_strokes, arm, p.hold[arm]);
            for (uint16_t j = 0; j < p.n_samples; ++j) {  // samples are sorted by time per arm
                const TrajSample& s = p.samples[j];
                if (s.arm != arm) continue;
                ArmState a = c.at(s.t);
                CHECKF(fabs(a.angle - s.angle) <= TRAJ_ANGLE_TOL, "%s arm %d t %.9g", p.name, arm, s.t);
            }
        }
    }
}

TEST(vectors_roll) {  // PLAN_ROLL plans: both arms, in the roll and in the holds around it
    SampleStats st;
    for (size_t i = 0; i < N_OF(ROLL_VECS); ++i) {
        const RollVec& r = ROLL_VECS[i];
        for (uint16_t j = 0; j < r.n_samples; ++j) st.check(r.name, r.samples[j], roll_eval(r.roll, r.samples[j].arm, r.samples[j].t));
    }
    st.print("roll samples");
    CHECK(st.total > 3000);
}

TEST(vectors_mit_commands) {
    for (size_t i = 0; i < N_OF(MIT_CMDS); ++i) {
        const MitCmdVec& v = MIT_CMDS[i];
        MitCommand c = {v.cmd[0], v.cmd[1], v.cmd[2], v.cmd[3], v.cmd[4]};
        uint8_t out[8] = {0};
        bool ok = mit_pack(c, MIT_LIMITS[v.model], out);
        CHECKF(ok == v.ok, "%s command %zu", MIT_MODEL_NAMES[v.model], i);
        if (ok && v.ok)
            CHECKF(memcmp(out, v.data, 8) == 0,
                   "%s (%g %g %g %g %g): %02x%02x%02x%02x%02x%02x%02x%02x vs %02x%02x%02x%02x%02x%02x%02x%02x",
                   MIT_MODEL_NAMES[v.model], c.position, c.velocity, c.kp, c.kd, c.torque, out[0], out[1], out[2],
                   out[3], out[4], out[5], out[6], out[7], v.data[0], v.data[1], v.data[2], v.data[3], v.data[4],
                   v.data[5], v.data[6], v.data[7]);
    }
    CHECK(N_OF(MIT_CMDS) > 100);
}

static bool close(double a, double b) { return fabs(a - b) <= MIT_REPLY_TOL * (1.0 + fabs(b)); }

TEST(vectors_mit_replies) {
    for (size_t i = 0; i < N_OF(MIT_REPLIES); ++i) {
        const MitReplyVec& v = MIT_REPLIES[i];
        MitReply r;
        bool ok = mit_unpack_reply(v.data, v.len, MIT_LIMITS[v.model], &r);
        CHECKF(ok == v.ok, "reply %zu", i);
        if (!ok || !v.ok) continue;
        CHECKF(r.motor_id == v.motor_id && close(r.position, v.position) && close(r.velocity, v.velocity) &&
                   close(r.current, v.current) && r.has_temperature == v.has_temperature &&
                   r.temperature == v.temperature && r.error == v.error,
               "reply %zu: %g %g %g", i, r.position, r.velocity, r.current);
    }
    CHECK(same(MIT_SPECIAL[0], MIT_ENTER, 8) && same(MIT_SPECIAL[1], MIT_EXIT, 8) && same(MIT_SPECIAL[2], MIT_ZERO, 8));
}

TEST(vectors_crc) {
    for (size_t i = 0; i < N_OF(CRC_VECS); ++i)
        CHECKF(crc16(CRC_VECS[i].data.p, CRC_VECS[i].data.n) == CRC_VECS[i].crc, "crc %zu", i);
}

TEST(vectors_cobs) {
    static uint8_t buf[1024];
    for (size_t i = 0; i < N_OF(COBS_VECS); ++i) {
        const CobsVec& v = COBS_VECS[i];
        size_t n = cobs_encode(v.raw.p, v.raw.n, buf, sizeof buf);
        CHECKF(same(v.enc, buf, n), "cobs encode %zu", i);
        size_t k = 0;
        CHECKF(cobs_decode(v.enc.p, v.enc.n, buf, &k) && same(v.raw, buf, k), "cobs decode %zu", i);
    }
    for (size_t i = 0; i < N_OF(COBS_DECODE_VECS); ++i) {
        const CobsDecodeVec& v = COBS_DECODE_VECS[i];
        size_t k = 0;
        bool ok = cobs_decode(v.enc.p, v.enc.n, buf, &k);
        CHECKF(ok == v.ok && (!ok || same(v.raw, buf, k)), "cobs decode error case %zu", i);
    }
}

TEST(vectors_frame_encode) {
    uint8_t wire[MAX_FRAME];
    for (size_t i = 0; i < N_OF(ENCODE_VECS); ++i) {
        const EncodeVec& v = ENCODE_VECS[i];
        size_t n = frame_encode(v.type, v.seq, v.body.p, v.body.n, wire, sizeof wire);
        CHECKF((n > 0) == v.ok && (!v.ok || same(v.wire, wire, n)), "encode %zu", i);
    }
}

TEST(vectors_frame_decode) {
    uint8_t buf[256];
    for (size_t i = 0; i < N_OF(DECODE_VECS); ++i) {
        const DecodeVec& v = DECODE_VECS[i];
        memcpy(buf, v.block.p, v.block.n);
        Frame f;
        FrameStatus st = frame_decode(buf, v.block.n, &f);
        CHECKF(st == v.status, "decode %zu: status %d, expected %d", i, (int)st, (int)v.status);
        if (st == FRAME_OK && v.status == FRAME_OK)
            CHECKF(f.type == v.type && f.seq == v.seq && same(v.body, f.body, f.body_len), "decode %zu", i);
    }
}

TEST(vectors_deframer_streams) {
    for (size_t i = 0; i < N_OF(STREAM_VECS); ++i) {
        const StreamVec& v = STREAM_VECS[i];
        Deframer d;
        Frame f;
        uint16_t got = 0;
        for (uint16_t j = 0; j < v.stream.n; ++j) {
            if (!d.feed(v.stream.p[j], &f)) continue;
            CHECKF(got < v.n_frames, "stream %zu: extra frame", i);
            if (got < v.n_frames) {
                const FrameVec& e = v.frames[got];
                CHECKF(f.type == e.type && f.seq == e.seq && same(e.body, f.body, f.body_len), "stream %zu frame %d", i, got);
            }
            ++got;
        }
        CHECKF(got == v.n_frames && d.dropped == v.dropped && d.overlong == v.overlong,
               "stream %zu: %d frames (%d), dropped %d (%d), overlong %d (%d)", i, got, v.n_frames, d.dropped,
               v.dropped, d.overlong, v.overlong);
    }
}
