// RLtools' TD3 training step at excavator-rl's shapes: `rl_tools::step` of the TD3 loop core
// (env step, batch gather, both critics' steps, the delayed actor step, Polyak updates) on
// an environment that costs nothing (OBS_DIM inputs, 4 actions), so the figure is the update.
// Build and run: benches/peers/side_by_side.py (g++ -O3 -march=native, OpenBLAS).
#include <rl_tools/operations/cpu_mux.h>
#include <rl_tools/nn/optimizers/adam/instance/operations_generic.h>
#include <rl_tools/nn/operations_cpu_mux.h>
#include <rl_tools/nn/layers/td3_sampling/operations_generic.h>
#include <rl_tools/nn_models/mlp/operations_generic.h>
#include <rl_tools/nn_models/sequential/operations_generic.h>
#include <rl_tools/nn/optimizers/adam/operations_generic.h>
#include <rl_tools/rl/environments/environments.h>
#include <rl_tools/rl/environments/operations_generic.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

namespace rlt = rl_tools;

#ifndef EXRL_OBS_DIM
#define EXRL_OBS_DIM 58
#endif
#ifndef EXRL_HIDDEN
#define EXRL_HIDDEN 64
#endif
#ifndef EXRL_NUM_LAYERS  // RLtools counts the output layer: 3 = two hidden layers
#define EXRL_NUM_LAYERS 3
#endif
#ifndef EXRL_BATCH
#define EXRL_BATCH 128
#endif

// A free environment: a state of EXRL_OBS_DIM numbers drifting with the action.
namespace rl_tools::rl::environments {
    namespace box { template <typename TI> struct Observation { static constexpr TI DIM = EXRL_OBS_DIM; }; }
    template <typename T_T, typename T_TI>
    struct Box: Environment<T_T, T_TI> {
        using T = T_T; using TI = T_TI;
        struct State { static constexpr TI DIM = EXRL_OBS_DIM; T x[EXRL_OBS_DIM]; TI t; };
        struct Parameters {};
        using Observation = box::Observation<TI>;
        using ObservationPrivileged = Observation;
        static constexpr TI N_AGENTS = 1;
        static constexpr TI ACTION_DIM = 4;
        static constexpr TI EPISODE_STEP_LIMIT = 2048;
    };
}
namespace rl_tools {
    template <typename DEV, typename T, typename TI> void malloc(DEV&, const rl::environments::Box<T, TI>&) {}
    template <typename DEV, typename T, typename TI> void free(DEV&, const rl::environments::Box<T, TI>&) {}
    template <typename DEV, typename T, typename TI> void init(DEV&, const rl::environments::Box<T, TI>&) {}
    template <typename DEV, typename T, typename TI, typename RNG>
    void sample_initial_parameters(DEV&, const rl::environments::Box<T, TI>&, typename rl::environments::Box<T, TI>::Parameters&, RNG&) {}
    template <typename DEV, typename T, typename TI>
    void initial_parameters(DEV&, const rl::environments::Box<T, TI>&, typename rl::environments::Box<T, TI>::Parameters&) {}
    template <typename DEV, typename T, typename TI, typename RNG>
    void sample_initial_state(DEV& device, const rl::environments::Box<T, TI>&, typename rl::environments::Box<T, TI>::Parameters&,
                              typename rl::environments::Box<T, TI>::State& s, RNG& rng) {
        for (TI i = 0; i < EXRL_OBS_DIM; i++) s.x[i] = random::uniform_real_distribution(device.random, (T)-1, (T)1, rng);
        s.t = 0;
    }
    template <typename DEV, typename T, typename TI>
    void initial_state(DEV&, const rl::environments::Box<T, TI>&, typename rl::environments::Box<T, TI>::Parameters&,
                       typename rl::environments::Box<T, TI>::State& s) {
        for (TI i = 0; i < EXRL_OBS_DIM; i++) s.x[i] = 0;
        s.t = 0;
    }
    template <typename DEV, typename T, typename TI, typename ACTION_SPEC, typename RNG>
    T step(DEV&, const rl::environments::Box<T, TI>&, typename rl::environments::Box<T, TI>::Parameters&,
           const typename rl::environments::Box<T, TI>::State& s, const Matrix<ACTION_SPEC>& a,
           typename rl::environments::Box<T, TI>::State& next, RNG&) {
        for (TI i = 0; i < EXRL_OBS_DIM; i++) next.x[i] = (T)0.99 * s.x[i] + (T)0.01 * get(a, 0, i % 4);
        next.t = s.t + 1;
        return 0.05;
    }
    template <typename DEV, typename T, typename TI, typename ACTION_SPEC, typename RNG>
    T reward(DEV&, const rl::environments::Box<T, TI>&, typename rl::environments::Box<T, TI>::Parameters&,
             const typename rl::environments::Box<T, TI>::State& s, const Matrix<ACTION_SPEC>&,
             const typename rl::environments::Box<T, TI>::State&, RNG&) {
        return -s.x[0] * s.x[0];
    }
    template <typename DEV, typename T, typename TI, typename OBS_TYPE, typename OBS_SPEC, typename RNG>
    void observe(DEV&, const rl::environments::Box<T, TI>&, const typename rl::environments::Box<T, TI>::Parameters&,
                 const typename rl::environments::Box<T, TI>::State& s, const OBS_TYPE&, Matrix<OBS_SPEC>& obs, RNG&) {
        for (TI i = 0; i < EXRL_OBS_DIM; i++) set(obs, 0, i, s.x[i]);
    }
    template <typename DEV, typename T, typename TI, typename RNG>
    bool terminated(DEV&, const rl::environments::Box<T, TI>&, typename rl::environments::Box<T, TI>::Parameters&,
                    const typename rl::environments::Box<T, TI>::State, RNG&) {
        return false;
    }
}

#include <rl_tools/rl/algorithms/td3/loop/core/config.h>
#include <rl_tools/rl/algorithms/td3/loop/core/operations_generic.h>

using DEVICE = rlt::devices::DEVICE_FACTORY<>;
using RNG = DEVICE::SPEC::RANDOM::ENGINE<>;
using TI = typename DEVICE::index_t;
using T = float;
using TYPE_POLICY = rlt::numeric_types::Policy<T>;
using ENVIRONMENT = rlt::rl::environments::Box<T, TI>;
constexpr TI WARMUP = 10000;

struct PARAMETERS: rlt::rl::algorithms::td3::loop::core::DefaultParameters<TYPE_POLICY, TI, ENVIRONMENT> {
    struct TD3_PARAMETERS: rlt::rl::algorithms::td3::DefaultParameters<TYPE_POLICY, TI> {
        static constexpr TI ACTOR_BATCH_SIZE = EXRL_BATCH;
        static constexpr TI CRITIC_BATCH_SIZE = EXRL_BATCH;
        static constexpr T GAMMA = 0.95;  // policy delay 2, smoothing and Polyak as RLtools' defaults
    };
    static constexpr TI N_WARMUP_STEPS = WARMUP;
    static constexpr TI N_WARMUP_STEPS_CRITIC = WARMUP;
    static constexpr TI N_WARMUP_STEPS_ACTOR = WARMUP;
    static constexpr TI STEP_LIMIT = 2000000;
    static constexpr TI REPLAY_BUFFER_CAP = 1000000;
    static constexpr TI ACTOR_HIDDEN_DIM = EXRL_HIDDEN;
    static constexpr TI ACTOR_NUM_LAYERS = EXRL_NUM_LAYERS;
    static constexpr TI CRITIC_HIDDEN_DIM = EXRL_HIDDEN;
    static constexpr TI CRITIC_NUM_LAYERS = EXRL_NUM_LAYERS;
    static constexpr bool COLLECT_EPISODE_STATS = false;
};
using CONFIG = rlt::rl::algorithms::td3::loop::core::Config<TYPE_POLICY, TI, RNG, ENVIRONMENT, PARAMETERS>;
using STATE = CONFIG::State<CONFIG>;

int main(int argc, char** argv) {
    TI steps = argc > 1 ? std::atoi(argv[1]) : 2000, reps = argc > 2 ? std::atoi(argv[2]) : 5;
    DEVICE device;
    auto* ts = new STATE;
    rlt::malloc(device, *ts);
    rlt::init(device, *ts, 0);
    for (TI i = 0; i < WARMUP + 200; i++) rlt::step(device, *ts);  // fill, then warm the update
    std::vector<double> rates;
    for (TI r = 0; r < reps; r++) {
        auto t0 = std::chrono::steady_clock::now();
        for (TI i = 0; i < steps; i++) rlt::step(device, *ts);
        double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        rates.push_back(steps / s);
    }
    std::sort(rates.begin(), rates.end());
    std::printf("{\"updates_per_s\": %.1f, \"min\": %.1f, \"max\": %.1f, \"obs_dim\": %d, \"hidden\": %d, \"layers\": %d, \"batch\": %d}\n",
                rates[rates.size() / 2], rates.front(), rates.back(), EXRL_OBS_DIM, EXRL_HIDDEN, EXRL_NUM_LAYERS, EXRL_BATCH);
    rlt::free(device, *ts);
    delete ts;
    return 0;
}
