// tlpm_test_cpp [SERVICE]: the C++ header over the C API: RAII handles that move, calls that
// return tlpm::Status, and the same bits as the C functions, in process and (with SERVICE)
// through a server. Built twice: with -fno-exceptions, and with exceptions (tlpm::check).
#include "tlpm.hpp"

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <utility>
#include <vector>

#define CHECK(cond, what)                                                        \
    do {                                                                         \
        if (!(cond)) {                                                           \
            std::fprintf(stderr, "FAIL line %d: %s (%s)\n", __LINE__, what, tlpm_last_error()); \
            return 1;                                                            \
        }                                                                        \
    } while (0)

int main(int argc, char** argv) {
    tlpm::Geometry g;
    CHECK(!g.valid(), "an empty handle");
    CHECK(tlpm::Geometry::make_default(g).ok() && g.valid(), "make_default");
    tlpm::Geometry moved(std::move(g));
    CHECK(!g.valid() && moved.valid(), "a geometry moves");
    g = std::move(moved);
    tlpm::Status bad = tlpm::Geometry::load("/nonexistent.toml", moved);
    CHECK(bad.code() == TLPM_ERR_GEOMETRY && !bad.message().empty() && !moved.valid(), "load error");
    const std::size_t n = 50;
    std::vector<double> poses(7 * n);
    for (std::size_t r = 0; r < n; r++) {
        double p[7] = {r * 1.5 - 30.0, 20.0 - r, 15.0 + 0.5 * r, 0.99, 0.1, 0.0995, 0.0};
        std::memcpy(&poses[7 * r], p, sizeof p);
    }
    std::vector<double> l(3 * n), phi(3 * n), l2(3 * n), phi2(3 * n);
    std::vector<std::uint32_t> st(n), st2(n);
    CHECK(g.ik(poses.data(), n, l.data(), phi.data(), st.data()).ok(), "ik");
    CHECK(tlpm_ik(g.get(), poses.data(), n, l2.data(), phi2.data(), st2.data()) == TLPM_OK, "C ik");
    CHECK(!std::memcmp(l.data(), l2.data(), 8 * l.size()) && !std::memcmp(phi.data(), phi2.data(), 8 * phi.size()),
          "the C++ call gives the C call's bits");
    std::vector<double> jac(TLPM_JACOBIAN_COLS * n), jac2(TLPM_JACOBIAN_COLS * n);
    CHECK(g.jacobian(poses.data(), n, jac.data(), st.data()).ok(), "jacobian");
    CHECK(g.jacobian(nullptr, n, jac.data(), st.data()).code() == TLPM_ERR_INVALID_ARGUMENT, "a NULL array");
#if defined(__cpp_exceptions) || defined(__EXCEPTIONS)
    bool thrown = false;
    try {
        tlpm::check(g.ik(nullptr, 1, l.data(), phi.data(), st.data()));
    } catch (const tlpm::Error& e) {
        thrown = e.code() == TLPM_ERR_INVALID_ARGUMENT && std::strlen(e.what()) > 0;
    }
    CHECK(thrown, "tlpm::check throws tlpm::Error");
#endif
    if (argc > 1) {
        tlpm::Client c;
        CHECK(tlpm::Client::connect(argv[1], c, 5.0).ok() && c.valid(), "connect");
        tlpm::Geometry served;
        CHECK(c.geometry(served).ok() && served.fingerprint() == g.fingerprint(), "the served geometry");
        CHECK(c.ik(poses.data(), n, l2.data(), phi2.data(), st2.data()).ok(), "client ik");
        CHECK(!std::memcmp(l.data(), l2.data(), 8 * l.size()) && !std::memcmp(phi.data(), phi2.data(), 8 * phi.size()),
              "through the server: the same bits");
        CHECK(c.jacobian(poses.data(), n, jac2.data(), st2.data()).ok(), "client jacobian");
        CHECK(!std::memcmp(jac.data(), jac2.data(), 8 * jac.size()), "jacobian: the same bits");
        tlpm::Client other;
        CHECK(tlpm::Client::connect("no/such", other).code() == TLPM_ERR_INVALID_ARGUMENT, "bad name");
        tlpm::Client c2(std::move(c));
        CHECK(!c.valid() && c2.valid() && c2.ik(poses.data(), 1, l2.data(), phi2.data(), st2.data()).ok(),
              "a client moves");
    }
    std::printf("cpp: ok%s\n", argc > 1 ? " (with a server)" : "");
    return 0;
}
