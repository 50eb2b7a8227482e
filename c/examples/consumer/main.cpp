// An outside program linked against an installed tlpm: IK of the home pose in process.
#include <tlpm.hpp>

#include <cstdio>

int main() {
    tlpm::Geometry g;
    if (auto s = tlpm::Geometry::make_default(g); !s) {
        std::fprintf(stderr, "geometry: %.*s\n", static_cast<int>(s.message().size()), s.message().data());
        return 1;
    }
    const double home[7] = {0, 0, 0, 1, 0, 0, 0};
    double l[3], phi[3];
    std::uint32_t status = 0;
    if (auto s = g.ik(home, 1, l, phi, &status); !s) {
        std::fprintf(stderr, "ik: %.*s\n", static_cast<int>(s.message().size()), s.message().data());
        return 1;
    }
    std::printf("tlpm %s: home l = (%g, %g, %g) mm, status %u\n", tlpm_version(), l[0], l[1], l[2], status);
    return status == TLPM_STATUS_OK ? 0 : 1;
}
