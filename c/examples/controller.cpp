// The C++ twin of examples/controller.rs: a fixed-rate control loop that uses a tlpm-server.
// Every cycle it computes the IK of its setpoint (a slow circle with a small tilt) and the
// tracking FK of the joint values it "measures" (the IK answer, with the previous pose as the
// hint), then sleeps until the next absolute deadline. At the end it prints the per-cycle
// latency of both calls (p50, p99, p99.9, max), how late the loop woke, and how many deadlines
// it missed.
//
//   target/release/tlpm-server --service robot1 &
//   build/c/tlpm_controller --service robot1 --rate-hz 1000 --seconds 5
#include "tlpm.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

namespace {

std::string arg(int argc, char** argv, const char* name, const char* fallback) {
    for (int i = 1; i + 1 < argc; i++)
        if (!std::strcmp(argv[i], name)) return argv[i + 1];
    return fallback;
}

// The q-th quantile of sorted nanoseconds, in µs.
double quantile_us(const std::vector<long long>& sorted, double q) {
    if (sorted.empty()) return 0.0;
    std::size_t k = static_cast<std::size_t>(q * static_cast<double>(sorted.size() - 1) + 0.5);
    return static_cast<double>(sorted[k]) / 1e3;
}

}  // namespace

int main(int argc, char** argv) {
    const std::string service = arg(argc, argv, "--service", "tlpm");
    const double rate_hz = std::atof(arg(argc, argv, "--rate-hz", "1000").c_str());
    const double seconds = std::atof(arg(argc, argv, "--seconds", "5").c_str());
    if (!(rate_hz > 0.0) || !(seconds > 0.0)) {
        std::fprintf(stderr, "controller: --rate-hz and --seconds must be positive\n");
        return 64;
    }
    tlpm::Client client;
    if (auto s = tlpm::Client::connect(service.c_str(), client); !s) {
        std::fprintf(stderr, "controller: %s (start one: tlpm-server --service %s)\n", tlpm_last_error(),
                     service.c_str());
        return 2;
    }
    using clock = std::chrono::steady_clock;
    const auto period = std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(1.0 / rate_hz));
    const std::size_t cycles = static_cast<std::size_t>(seconds * rate_hz);
    std::vector<long long> latency, lateness;
    latency.reserve(cycles);
    lateness.reserve(cycles);
    std::size_t missed = 0, flagged = 0;
    double hint[7] = {0, 0, 0, 1, 0, 0, 0};
    const auto start = clock::now();
    for (std::size_t k = 0; k < cycles; k++) {
        const auto due = start + period * static_cast<long long>(k);
        std::this_thread::sleep_until(due);
        const auto woke = clock::now();
        lateness.push_back(std::chrono::duration_cast<std::chrono::nanoseconds>(woke - due).count());
        // The setpoint: a 40 mm circle at 0.5 Hz, with a small tilt.
        const double t = static_cast<double>(k) / rate_hz;
        const double s = std::sin(M_PI * t), c = std::cos(M_PI * t);
        const double hs = std::sin(0.05 * s), hc = std::cos(0.05 * s);
        const double pose[7] = {40.0 * c, 40.0 * s, 20.0, hc, hs, 0.0, 0.0};
        double l[3], phi[3], inputs[6], tracked[7];
        std::uint32_t ik_status = 0, fk_status = 0;
        tlpm::Status st = client.ik(pose, 1, l, phi, &ik_status);
        if (st) {
            std::memcpy(inputs, l, sizeof l);
            std::memcpy(inputs + 3, phi, sizeof phi);
            // Tracking FK of the "measured" joints from the previous pose.
            st = client.fk_track(inputs, hint, 1, tracked, &fk_status);
        }
        if (!st) {
            std::fprintf(stderr, "controller: cycle %zu: %s\n", k, tlpm_last_error());
            return 2;
        }
        if (fk_status != TLPM_STATUS_OK) flagged++;
        std::memcpy(hint, tracked, sizeof hint);
        const auto done = clock::now();
        latency.push_back(std::chrono::duration_cast<std::chrono::nanoseconds>(done - woke).count());
        if (done > due + period) missed++;
    }
    std::sort(latency.begin(), latency.end());
    std::sort(lateness.begin(), lateness.end());
    std::printf(
        "%zu cycles at %g Hz: IK + tracking FK per cycle p50 %.1f µs, p99 %.1f µs, p99.9 %.1f µs, max %.1f µs\n",
        cycles, rate_hz, quantile_us(latency, 0.5), quantile_us(latency, 0.99), quantile_us(latency, 0.999),
        quantile_us(latency, 1.0));
    std::printf("wake-up lateness p50 %.1f µs, p99 %.1f µs; deadlines missed: %zu; rows flagged: %zu\n",
                quantile_us(lateness, 0.5), quantile_us(lateness, 0.99), missed, flagged);
    return 0;
}
