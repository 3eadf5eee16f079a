// ComMDM beyond parity (tests/nn/test_parity.cpp has the PyTorch fixtures): the original's
// parameter count and key names at full size, loading a single-person prior with the split
// renames, the frozen prior (bit-identical after 50 AdamW steps, no gradient computed for it),
// the prior kept in eval mode in training, P > 2 persons, and config and input errors.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include <filesystem>
#include <map>

#include "nn/commdm.h"
#include "nn/optim.h"
#include "support/expect.h"
#include "support/gradcheck.h"
#include "support/temp_dir.h"
#include "tensor/autograd.h"
#include "tensor/ops.h"

namespace pm {
namespace {

nn::ComMdmConfig tiny(int64_t split = 2, const std::string& func = "in_both_out_cur") {
  nn::ComMdmConfig c;
  c.prior.latent_dim = 16, c.prior.layers = 3, c.prior.heads = 2, c.prior.ff_size = 24, c.prior.njoints = 9;
  c.prior.clip_dim = 5;
  c.split = split, c.func = func, c.heads = 2, c.ff_size = 20;
  return c;
}

struct Pair {
  Tensor a, b, text;
  IndexTensor t;
};
Pair pair(int64_t B, int64_t T1, uint64_t seed) {
  return {testing::rand_input(Shape{B, T1, 9}, seed, false), testing::rand_input(Shape{B, T1, 9}, seed + 1, false),
          testing::rand_input(Shape{B, 5}, seed + 2, false), IndexTensor(Shape{B}, std::vector<int64_t>(B, 42))};
}

std::map<std::string, std::vector<float>> values(const nn::Module& m, bool block) {
  std::map<std::string, std::vector<float>> out;
  for (const auto& [k, p] : m.named_parameters())
    if ((k.rfind("multi_person.", 0) == 0) == block) out[k] = p.to_vector();
  return out;
}

TEST(ComMdm, FullSizeHasTheOriginalsTrainableCountAndKeys) {
  nn::ComMdmConfig c;  // D 512, 8 layers, split 8, in_both_out_cur, 2 block layers, 4 heads, ff 1024
  Generator init(1);
  nn::ComMdm m(c, init);
  EXPECT_EQ(m.num_parameters(true), 4737028);  // spec §5.2
  EXPECT_EQ(m.num_parameters(), 17880327 + 4737028);
  std::map<std::string, Shape> keys;
  for (const auto& [k, t] : m.state_dict()) keys[k] = t.shape();
  EXPECT_EQ(keys.at("multi_person.aggregation.weight"), (Shape{512, 1024}));
  EXPECT_EQ(keys.at("multi_person.canon_agg.weight"), (Shape{512, 8}));
  EXPECT_EQ(keys.at("multi_person.canon_out.weight"), (Shape{4, 512}));
  EXPECT_EQ(keys.at("multi_person.model.layers.1.linear1.weight"), (Shape{1024, 512}));
  EXPECT_TRUE(keys.count("seqTransEncoder_start.layers.7.self_attn.in_proj_weight"));
  for (const auto& [k, s] : keys) {
    EXPECT_NE(k.rfind("seqTransEncoder_end.", 0), 0u) << k;  // split 8: the end half is empty
    EXPECT_NE(k.rfind("seqTransEncoder.", 0), 0u) << k;
  }
  // in_other has no aggregation.
  c.func = "in_other_out_cond";
  nn::ComMdm other(c, init);
  EXPECT_EQ(other.num_parameters(true), 4737028 - 524800);
}

TEST(ComMdm, LoadsASinglePersonPriorWithTheSplitRenames) {
  testing::TempDir dir;
  const nn::ComMdmConfig c = tiny(2, "in_both_out_direct");
  Generator init(3);
  nn::Mdm prior(c.prior, init);
  nn::save_mdm(dir.file("prior.h5"), prior);
  Generator block_init(4);
  auto com = nn::commdm_from_prior(dir.file("prior.h5"), c, block_init);
  std::map<std::string, std::vector<float>> ours;
  for (const auto& [k, t] : com->state_dict()) ours[k] = t.to_vector();
  for (const auto& [k, t] : prior.state_dict()) {
    std::string key = k;
    if (k.rfind("seqTransEncoder.layers.2.", 0) == 0) key = "seqTransEncoder_end.layers.0." + k.substr(25);
    else if (k.rfind("seqTransEncoder.", 0) == 0) key = "seqTransEncoder_start." + k.substr(16);
    ASSERT_TRUE(ours.count(key)) << key;
    EXPECT_EQ(ours.at(key), t.to_vector()) << key;
  }
  // out_direct adds nothing to the prior's activations, so the frames are the prior's own x0.
  com->eval();
  prior.eval();
  Pair in = pair(2, 7, 10);
  const std::vector<Tensor> y = com->forward_persons({in.a, in.b}, in.t, in.text);
  const Tensor want = prior.forward(narrow(in.a, 1, 1, 6), in.t, in.text);
  EXPECT_EQ(narrow(y[0], 1, 1, 6).to_vector(), want.to_vector());
  // Frame 0 is the 4 canon numbers, zero-padded.
  for (int64_t f = nn::ComMdm::kCanon; f < 9; ++f) EXPECT_EQ(y[0].data()[f], 0.0f);
  EXPECT_NE(y[0].data()[0], 0.0f);
  // A ComMDM file is not a prior, and a prior is not a ComMDM file.
  nn::Checkpoint ck;
  ck.state_dict = com->state_dict(), ck.config = c.to_json();
  nn::save_checkpoint(dir.file("com.h5"), ck);
  testing::expect_error([&] { nn::commdm_from_prior(dir.file("com.h5"), c, block_init); }, {"already a ComMDM"});
  testing::expect_error([&] { nn::load_commdm(dir.file("prior.h5")); }, {"not a ComMDM checkpoint"});
  EXPECT_EQ(nn::load_commdm(dir.file("com.h5"))->state_dict().size(), com->state_dict().size());
  nn::ComMdmConfig deep = c;
  deep.split = 4;
  testing::expect_error([&] { nn::commdm_from_prior(dir.file("prior.h5"), deep, block_init); },
                        {"has 3 layers", "after layer 4"});
}

TEST(ComMdm, BlockOnlyFilesLoadTheirPriorAndCheckIt) {
  testing::TempDir dir;
  const nn::ComMdmConfig c = tiny(2);
  Generator init(3);
  nn::Mdm prior(c.prior, init);
  nn::save_mdm(dir.file("prior.h5"), prior);
  Generator block_init(4);
  auto com = nn::commdm_from_prior(dir.file("prior.h5"), c, block_init);
  nn::Checkpoint whole;
  whole.state_dict = com->state_dict(), whole.config = com->com_config.to_json();
  const nn::Checkpoint slim = nn::block_only_checkpoint(whole, dir.file("prior.h5"), dir.path.string());
  for (const auto& [k, t] : slim.state_dict) EXPECT_EQ(k.rfind("multi_person.", 0), 0u) << k;
  EXPECT_EQ(slim.config.at("prior_file"), "prior.h5");  // relative to the block's folder
  nn::save_checkpoint(dir.file("block.h5"), slim);
  std::map<std::string, std::vector<float>> a, b;
  for (const auto& [k, t] : com->state_dict()) a[k] = t.to_vector();
  for (const auto& [k, t] : nn::load_commdm(dir.file("block.h5"))->state_dict()) b[k] = t.to_vector();
  EXPECT_EQ(a, b);
  // Another prior under that name is refused, and so is a missing one.
  Generator other(5);
  nn::save_mdm(dir.file("prior.h5"), nn::Mdm(c.prior, other));
  testing::expect_error([&] { nn::load_commdm(dir.file("block.h5")); }, {"other weights than the block was trained on"});
  testing::expect_error([&] { nn::block_only_checkpoint(whole, dir.file("prior.h5"), dir.path.string()); },
                        {"not the prior inside this ComMDM"});
  std::filesystem::remove(dir.file("prior.h5"));
  testing::expect_error([&] { nn::load_commdm(dir.file("block.h5")); }, {"prior.h5", "is missing"});
}

// 50 AdamW steps on an x0-MSE of the current person: only the block moves, and the prior's
// parameters never receive a gradient (Parity.ComMdm checks that none is even allocated).
TEST(ComMdm, TrainingChangesOnlyTheBlock) {
  nn::ComMdmConfig c = tiny(2);
  Generator init(5), gen(6);
  nn::ComMdm m(c, init);
  m.set_generator(&gen);
  const auto prior_before = values(m, false), block_before = values(m, true);
  nn::FlatParameters flat = nn::flatten_parameters(m);
  nn::AdamW opt(flat, nn::AdamWOptions{1e-3});
  m.train();
  for (int step = 0; step < 50; ++step) {
    Pair in = pair(3, 6, 100 + static_cast<uint64_t>(step));
    flat.zero_grad();
    const Tensor x0 = m.forward_persons({in.a, in.b}, in.t, in.text, {}, {0})[0];
    Tensor loss = mse_loss(x0, in.a);
    loss.backward();
    // Every parameter has a slot in the flat gradient buffer; the prior's stay zero.
    for (const auto& [k, p] : m.named_parameters()) {
      if (k.rfind("multi_person.", 0) == 0) continue;
      const std::vector<float> g = p.grad().to_vector();
      ASSERT_EQ(g, std::vector<float>(g.size(), 0.0f)) << "step " << step << ": " << k;
    }
    opt.step();
  }
  EXPECT_EQ(values(m, false), prior_before);  // bit-identical prior
  int moved = 0;
  for (const auto& [k, v] : values(m, true)) moved += v != block_before.at(k);
  EXPECT_EQ(moved, static_cast<int>(block_before.size()));
}

// The frozen prior stays in eval mode in training (no dropout), the block trains; prior_dropout
// brings the original's behaviour back.
TEST(ComMdm, FrozenPriorRunsWithoutDropoutUnlessAsked) {
  nn::ComMdmConfig c = tiny(3, "in_both_out_direct");
  c.prior.cond_mask_prob = 0.0f;
  Generator init(7), gen(8);
  nn::ComMdm m(c, init);
  m.set_generator(&gen);
  Pair in = pair(2, 6, 20);
  m.eval();
  const Tensor ref = m.forward_persons({in.a, in.b}, in.t, in.text)[0];
  m.train();
  EXPECT_TRUE(m.training());
  EXPECT_TRUE(m.multi_person->training());
  EXPECT_FALSE(m.sequence_pos_encoder->training());
  const Tensor a = m.forward_persons({in.a, in.b}, in.t, in.text)[0];
  // The frames come from the prior alone (out_direct): identical to eval mode. The canon head is
  // the block's, with dropout: different.
  EXPECT_EQ(narrow(a, 1, 1, 5).to_vector(), narrow(ref, 1, 1, 5).to_vector());
  EXPECT_NE(a.data()[0], ref.data()[0]);
  c.prior_dropout = true;
  nn::ComMdm orig(c, init);
  orig.set_generator(&gen);
  orig.eval();
  const Tensor orig_ref = orig.forward_persons({in.a, in.b}, in.t, in.text)[0];
  orig.train();
  EXPECT_TRUE(orig.sequence_pos_encoder->training());
  // With the prior's dropout on, the prior's own frames change too.
  const Tensor b = orig.forward_persons({in.a, in.b}, in.t, in.text)[0];
  EXPECT_NE(narrow(b, 1, 1, 5).to_vector(), narrow(orig_ref, 1, 1, 5).to_vector());
}

TEST(ComMdm, ThreePersonsReadTheMeanOfTheOthers) {
  nn::ComMdmConfig c = tiny(2);
  Generator init(9);
  nn::ComMdm m(c, init);
  m.eval();
  Pair in = pair(2, 5, 30), more = pair(2, 5, 40);
  const std::vector<Tensor> three = m.forward_persons({in.a, in.b, more.a}, in.t, in.text);
  ASSERT_EQ(three.size(), 3u);
  for (const auto& y : three) EXPECT_EQ(y.shape(), (Shape{2, 5, 9}));
  // Person 2 alone, computed on request, is the same as in the full call.
  const std::vector<Tensor> only = m.forward_persons({in.a, in.b, more.a}, in.t, in.text, {}, {2});
  EXPECT_EQ(only[0].to_vector(), three[2].to_vector());
  // With two persons, each reads exactly the other: swapping the pair swaps the outputs.
  const std::vector<Tensor> ab = m.forward_persons({in.a, in.b}, in.t, in.text);
  const std::vector<Tensor> ba = m.forward_persons({in.b, in.a}, in.t, in.text);
  EXPECT_EQ(ab[0].to_vector(), ba[1].to_vector());
  EXPECT_EQ(ab[1].to_vector(), ba[0].to_vector());
  // A third person changes what the first sees.
  EXPECT_NE(three[0].to_vector(), ab[0].to_vector());
}

TEST(ComMdm, CanonSigmaPreconditionsTheCanonPath) {
  // With canon_sigma s the block reads each canon times c_in = 1/sqrt(v) and predicts
  // c_skip * canon_t + c_out * head, v = a s^2 + 1 - a, a = alpha_bar_t. So it equals the plain
  // block fed the canons times c_in, with its canon head scaled by c_out and c_skip * canon_t added.
  nn::ComMdmConfig c = tiny(2);
  Generator init(9);
  nn::ComMdm plain(c, init);
  c.canon_sigma = 0.1f;
  Generator init2(9);
  nn::ComMdm m(c, init2);
  plain.eval(), m.eval();
  EXPECT_EQ(m.num_parameters(true), plain.num_parameters(true));  // no parameter of its own
  EXPECT_FALSE(plain.com_config.to_json().contains("canon_sigma"));  // the original's config, unchanged
  EXPECT_FLOAT_EQ(nn::ComMdmConfig::from_json(m.com_config.to_json()).canon_sigma, 0.1f);
  // The cosine schedule's alpha_bar_t = f((t + 1) / 1000) / f(0) below its cap, f(u) = cos((u + 0.008) / 1.008 pi/2)^2.
  auto f = [](double u) { return std::pow(std::cos((u + 0.008) / 1.008 * M_PI / 2), 2); };
  const std::vector<int64_t> ts = {0, 20, 500};
  Pair in = pair(3, 5, 31);
  in.t = IndexTensor(Shape{3}, ts);
  Tensor a2 = in.a.clone(), b2 = in.b.clone();
  std::vector<double> skip(3), out(3);
  for (int64_t r = 0; r < 3; ++r) {
    const double a = f((ts[r] + 1) / 1000.0) / f(0), v = a * 0.01 + 1 - a;
    skip[r] = std::sqrt(a) * 0.01 / v, out[r] = 0.1 * std::sqrt((1 - a) / v);
    for (int64_t k = 0; k < nn::ComMdm::kCanon; ++k) {
      a2.data()[r * 5 * 9 + k] *= static_cast<float>(1 / std::sqrt(v));
      b2.data()[r * 5 * 9 + k] *= static_cast<float>(1 / std::sqrt(v));
    }
  }
  const std::vector<Tensor> got = m.forward_persons({in.a, in.b}, in.t, in.text);
  const std::vector<Tensor> ref = plain.forward_persons({a2, b2}, in.t, in.text);
  for (int p = 0; p < 2; ++p) {
    const Tensor& x = p == 0 ? in.a : in.b;
    for (int64_t r = 0; r < 3; ++r) {
      for (int64_t k = 0; k < nn::ComMdm::kCanon; ++k) {
        const int64_t i = r * 5 * 9 + k;
        EXPECT_NEAR(got[p].data()[i], skip[r] * x.data()[i] + out[r] * ref[p].data()[i], 2e-6) << p << " " << r << " " << k;
      }
      // The motion frames see the same canon token, so they are the plain block's.
      for (int64_t i = r * 5 * 9 + 9; i < (r + 1) * 5 * 9; ++i) EXPECT_NEAR(got[p].data()[i], ref[p].data()[i], 1e-6);
    }
  }
  // Nearly noise-free (t = 0: a = 1 - 4.1e-5) the prediction is nearly the noisy canon itself.
  EXPECT_NEAR(skip[0], 0.996, 1e-3);
  EXPECT_LT(out[0], 0.007);
  EXPECT_GT(out[2], 0.09);  // t = 500: mostly the head's
  // Gradients reach the block through the preconditioned path.
  Tensor loss = sum(m.forward_persons({in.a, in.b}, in.t, in.text)[0].narrow(1, 0, 1));
  loss.backward();
  const std::vector<float> g = m.multi_person->canon_agg->weight.grad().to_vector();
  EXPECT_TRUE(std::any_of(g.begin(), g.end(), [](float v) { return v != 0.0f; }));
  testing::expect_error([] {
    nn::ComMdmConfig bad = tiny(2);
    bad.canon_sigma = -1;
    bad.validate();
  }, {"canon_sigma must be 0 (off) or a positive number, got -1"});
}

TEST(ComMdm, PersonRolesBreakThePairsSymmetry) {
  // Without roles the block is symmetric (above: swapping the pair swaps the outputs), so persons
  // whose canons are mirror images regress to one canon. With person_roles a learned token says
  // which person owns the canon frame: the role, not the position in the call, is what counts.
  nn::ComMdmConfig c = tiny(2);
  Generator init(9);
  const nn::ComMdm plain(c, init);
  c.person_roles = true;
  Generator init2(9);
  nn::ComMdm m(c, init2);
  m.eval();
  // The role table is an extra block parameter, initialised after the others (which are as without it).
  ASSERT_NE(m.multi_person->role_emb, nullptr);
  EXPECT_EQ(m.multi_person->role_emb->weight.shape(), (Shape{2, 16}));
  EXPECT_EQ(m.num_parameters(true), plain.num_parameters(true) + 2 * 16);
  EXPECT_EQ(m.multi_person->canon_out->weight.to_vector(), plain.multi_person->canon_out->weight.to_vector());
  EXPECT_FALSE(plain.com_config.to_json().contains("person_roles"));  // the original's config, unchanged
  EXPECT_TRUE(nn::ComMdmConfig::from_json(m.com_config.to_json()).person_roles);
  Pair in = pair(2, 5, 30);
  const std::vector<Tensor> ab = m.forward_persons({in.a, in.b}, in.t, in.text);
  const std::vector<Tensor> ba = m.forward_persons({in.b, in.a}, in.t, in.text);
  EXPECT_NE(ab[0].to_vector(), ba[1].to_vector());  // a as person 0 is not a as person 1
  // The same roles given explicitly, swapped with the persons, give the same outputs back.
  const std::vector<Tensor> ba_roles = m.forward_persons({in.b, in.a}, in.t, in.text, {}, {}, {{1, 1}, {0, 0}});
  EXPECT_EQ(ab[0].to_vector(), ba_roles[1].to_vector());
  EXPECT_EQ(ab[1].to_vector(), ba_roles[0].to_vector());
  // Per row: row 0 with default roles, row 1 swapped.
  const std::vector<Tensor> mixed = m.forward_persons({in.a, in.b}, in.t, in.text, {}, {}, {{0, 1}, {1, 0}});
  EXPECT_EQ(mixed[0].narrow(0, 0, 1).to_vector(), ab[0].narrow(0, 0, 1).to_vector());
  EXPECT_NE(mixed[0].narrow(0, 1, 1).to_vector(), ab[0].narrow(0, 1, 1).to_vector());
  testing::expect_error([&] { m.forward_persons({in.a, in.b}, in.t, in.text, {}, {}, {{0, 2}, {1, 0}}); },
                        {"a role is 0", "got 2"});
  testing::expect_error([&] { m.forward_persons({in.a, in.b}, in.t, in.text, {}, {}, {{0}, {1}}); },
                        {"a role per row (2)", "got 1"});
  // The role table trains with the block (and gets a gradient through the canon token).
  m.train();
  Generator gen(6);
  m.set_generator(&gen);
  Tensor loss = mse_loss(m.forward_persons({in.a, in.b}, in.t, in.text, {}, {0})[0], in.a);
  loss.backward();
  const std::vector<float> g = m.multi_person->role_emb->weight.grad().to_vector();
  EXPECT_NE(g, std::vector<float>(g.size(), 0.0f));
}

TEST(ComMdm, BlockWordsAreABagOfTheCaptionsWords) {
  EXPECT_EQ(nn::caption_words("Two people SHAKE hands, then hug!"),
            (std::vector<std::string>{"two", "people", "shake", "hands", "then", "hug"}));
  nn::ComMdmConfig c = tiny(2);
  c.block_words = {"hands", "hug", "shake"};
  Generator init(9);
  nn::ComMdm m(c, init);
  m.eval();
  ASSERT_NE(m.multi_person->words, nullptr);
  EXPECT_EQ(m.multi_person->words->weight.shape(), (Shape{16, 3}));
  EXPECT_EQ(nn::ComMdmConfig::from_json(m.com_config.to_json()).block_words, c.block_words);
  // Fractions of each caption's words; words outside the vocabulary count only in the denominator.
  const Tensor bag = m.bag_of_words({"they shake hands", "HUG", "nothing known here"});
  EXPECT_EQ(bag.shape(), (Shape{3, 3}));
  const std::vector<float> want = {1.0f / 3, 0, 1.0f / 3, 0, 1, 0, 0, 0, 0};
  for (size_t k = 0; k < want.size(); ++k) EXPECT_FLOAT_EQ(bag.to_vector()[k], want[k]) << k;
  // The words change the output; no words given is the bag of zeros.
  Pair in = pair(3, 5, 30);
  const std::vector<Tensor> with = m.forward_persons({in.a, in.b}, in.t, in.text, {}, {}, {}, bag);
  const std::vector<Tensor> none = m.forward_persons({in.a, in.b}, in.t, in.text);
  const std::vector<Tensor> zeros = m.forward_persons({in.a, in.b}, in.t, in.text, {}, {}, {}, Tensor::zeros(Shape{3, 3}));
  EXPECT_NE(with[0].narrow(0, 0, 1).to_vector(), none[0].narrow(0, 0, 1).to_vector());
  EXPECT_EQ(none[0].to_vector(), zeros[0].to_vector());
  EXPECT_EQ(with[0].narrow(0, 2, 1).to_vector(), none[0].narrow(0, 2, 1).to_vector());  // nothing known: as none
  // An unconditional row drops its words with its text.
  const std::vector<uint8_t> uncond = {1, 0, 0};
  const std::vector<Tensor> dropped = m.forward_persons({in.a, in.b}, in.t, in.text, uncond, {}, {}, bag);
  const std::vector<Tensor> dropped_none = m.forward_persons({in.a, in.b}, in.t, in.text, uncond);
  EXPECT_EQ(dropped[0].narrow(0, 0, 1).to_vector(), dropped_none[0].narrow(0, 0, 1).to_vector());
  EXPECT_NE(dropped[0].narrow(0, 1, 1).to_vector(), dropped_none[0].narrow(0, 1, 1).to_vector());
  testing::expect_error([&] { m.forward_persons({in.a, in.b}, in.t, in.text, {}, {}, {}, Tensor::zeros(Shape{3, 4})); },
                        {"bag of words of shape [3, 3]", "[3, 4]"});
  // Without block_words there is no bag.
  EXPECT_FALSE(nn::ComMdm(tiny(2), init).bag_of_words({"shake"}).defined());
  nlohmann::json j = m.com_config.to_json();
  j["block_words"] = "hands";
  testing::expect_error([&] { nn::ComMdmConfig::from_json(j); }, {"block_words must be an array"});
}

TEST(ComMdm, BadConfigsAndInputsFailClearly) {
  auto from = [](nlohmann::json j) { return nn::ComMdmConfig::from_json(j); };
  nlohmann::json j = tiny().to_json();
  j["multi_backbone_split"] = 9;
  testing::expect_error([&] { from(j); }, {"multi_backbone_split must be in [1, 3]", "got 9"});
  j = tiny().to_json();
  j["multi_func"] = "in_all_out_cur";
  testing::expect_error([&] { from(j); }, {"multi_func 'in_all_out_cur'"});
  j = tiny().to_json();
  j["predict_6dof"] = false;
  testing::expect_error([&] { from(j); }, {"predict_6dof must be true"});
  j = tiny().to_json();
  j["multi_num_layers"] = "two";
  testing::expect_error([&] { from(j); }, {"multi_num_layers", "wrong type"});
  EXPECT_EQ(from(tiny().to_json()).to_json(), tiny().to_json());  // round trip

  Generator init(1);
  // The constructor validates too: a config built in code gets the same checks as one from a file.
  testing::expect_error([&] { nn::ComMdm bad(tiny(2, "in_both_out_curr"), init); }, {"multi_func 'in_both_out_curr'"});
  nn::ComMdmConfig masked = tiny();
  masked.prior.mask_frames = true;
  testing::expect_error([&] { nn::ComMdm bad(masked, init); }, {"mask_frames"});
  // A ComMDM checkpoint given where a single-person prior is expected says so.
  nn::Checkpoint ck;
  ck.config = tiny().to_json();
  testing::expect_error([&] { nn::mdm_from_checkpoint(ck, "pair.h5"); }, {"pair.h5", "ComMDM", "single-person"});
  nn::ComMdm m(tiny(), init);
  m.eval();
  Pair in = pair(2, 5, 50);
  testing::expect_error([&] { m.forward_persons({in.a}, in.t, in.text); }, {"at least 2 persons"});
  testing::expect_error([&] { m.forward_persons({in.a, narrow(in.b, 1, 0, 4)}, in.t, in.text); },
                        {"same shape", "person 1"});
  testing::expect_error([&] { m.forward_persons({in.a, in.b}, in.t, in.text, {}, {2}); }, {"no person 2 of 2"});
  testing::expect_error([&] { m.forward_persons({narrow(in.a, 1, 0, 1), narrow(in.b, 1, 0, 1)}, in.t, in.text); },
                        {"canon frame first"});
}

}  // namespace
}  // namespace pm
