// A counting scalar for the instrumented build of a generated controller (zetagen verify):
// the generated C is compiled as C++ with PREFIX_REAL=zgc, so that every arithmetic
// operation, comparison and libm call it executes increments one counter of its kind.
#include <cmath>

struct zg_counts {
    unsigned long add, mul, div, sqrt_, sin_, cos_, call, cmp;
};
extern zg_counts zg_n;

struct zgc {
    double v;
    zgc() : v(0.0) {}
    zgc(double x) : v(x) {}
};

inline zgc operator+(zgc a, zgc b) { ++zg_n.add; return zgc(a.v + b.v); }
inline zgc operator-(zgc a, zgc b) { ++zg_n.add; return zgc(a.v - b.v); }
inline zgc operator-(zgc a) { ++zg_n.add; return zgc(-a.v); }
inline zgc operator*(zgc a, zgc b) { ++zg_n.mul; return zgc(a.v * b.v); }
inline zgc operator/(zgc a, zgc b) { ++zg_n.div; return zgc(a.v / b.v); }
inline bool operator<(zgc a, zgc b) { ++zg_n.cmp; return a.v < b.v; }
inline bool operator<=(zgc a, zgc b) { ++zg_n.cmp; return a.v <= b.v; }
inline bool operator>(zgc a, zgc b) { ++zg_n.cmp; return a.v > b.v; }
inline bool operator==(zgc a, zgc b) { ++zg_n.cmp; return a.v == b.v; }
inline bool operator!=(zgc a, zgc b) { ++zg_n.cmp; return a.v != b.v; }

#define ZG_UNARY(name, counter, fn) \
    inline zgc name(zgc a) { ++zg_n.counter; return zgc(fn(a.v)); } \
    inline zgc name##f(zgc a) { ++zg_n.counter; return zgc(fn(a.v)); }
#define ZG_BINARY(name, counter, fn) \
    inline zgc name(zgc a, zgc b) { ++zg_n.counter; return zgc(fn(a.v, b.v)); } \
    inline zgc name##f(zgc a, zgc b) { ++zg_n.counter; return zgc(fn(a.v, b.v)); }

ZG_UNARY(sqrt, sqrt_, std::sqrt)
ZG_UNARY(sin, sin_, std::sin)
ZG_UNARY(cos, cos_, std::cos)
ZG_UNARY(tan, call, std::tan)
ZG_UNARY(exp, call, std::exp)
ZG_UNARY(log, call, std::log)
ZG_UNARY(atan, call, std::atan)
ZG_UNARY(fabs, cmp, std::fabs)
ZG_BINARY(pow, call, std::pow)
ZG_BINARY(atan2, call, std::atan2)
ZG_BINARY(fmin, cmp, std::fmin)
ZG_BINARY(fmax, cmp, std::fmax)
